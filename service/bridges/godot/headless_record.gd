# Headless run of the example (CI, or a quick check without the editor):
#
#   godot3-server --path DIR -s headless_record.gd -- --rig rig.json --port 39539 \
#       --out poses.jsonl [--frames N] [--idle S] [--timeout S] [--ready FILE]
#
# Builds the Skeleton of vmc_skeleton.gd from the rig, receives VMC, and after every frame
# (/VMC/Ext/OK) writes one JSON line: {"frame", "t", "complete", "bones": {name: [x, y, z, qx,
# qy, qz, qw]}} with each bone's global pose (Skeleton space = the server's world: glTF axes).
# Quits after N frames (exit 0), or --idle S seconds after the last frame once a second one
# came (exit 0: the stream ended, some datagrams may have been lost), or after --timeout S
# without a frame (exit 3).
extends SceneTree

var skeleton
var out = File.new()
var want = 0
var timeout = 20.0
var idle_limit = 0.0
var idle = 0.0


func _init():
	var args = _args()
	skeleton = load("res://vmc_skeleton.gd").new()
	skeleton.rig_path = args.get("rig", "res://rig.json")
	skeleton.port = int(args.get("port", "39539"))
	want = int(args.get("frames", "0"))
	timeout = float(args.get("timeout", "20"))
	idle_limit = float(args.get("idle", "0"))
	if out.open(args.get("out", "user://poses.jsonl"), File.WRITE) != OK:
		printerr("cannot write ", args.get("out"))
		quit(2)
		return
	skeleton.connect("frame_applied", self, "_on_frame")
	root.add_child(skeleton)
	if skeleton.get_bone_count() == 0:
		printerr("no rig loaded from ", skeleton.rig_path)
		quit(2)
		return
	if args.has("ready"):
		var r = File.new()
		r.open(args["ready"], File.WRITE)
		r.store_line(JSON.print({"bones": skeleton.get_bone_count(), "port": skeleton.port}))
		r.close()
	print("listening on UDP ", skeleton.port, " with ", skeleton.get_bone_count(), " bones")


func _args():
	var a = {}
	var argv = OS.get_cmdline_args()
	var k = 0
	while k < argv.size():
		if argv[k].begins_with("--") and k + 1 < argv.size():
			a[argv[k].substr(2, argv[k].length() - 2)] = argv[k + 1]
			k += 2
		else:
			k += 1
	return a


func _on_frame(seconds):
	idle = 0.0
	var bones = []
	for i in range(skeleton.get_bone_count()):
		var g = skeleton.get_bone_global_pose(i)
		var q = g.basis.get_rotation_quat()
		var v = []
		for x in [g.origin.x, g.origin.y, g.origin.z, q.x, q.y, q.z, q.w]:
			v.append("%.9f" % x)                # JSON.print keeps only 6 digits
		bones.append(JSON.print(skeleton.get_bone_name(i)) + ": [" + PoolStringArray(v).join(", ") + "]")
	out.store_line('{"frame": %d, "t": %s, "complete": %s, "bones": {%s}}' % [skeleton.frames,
			"%.9f" % seconds, "true" if skeleton.complete else "false", PoolStringArray(bones).join(", ")])
	if want > 0 and skeleton.frames >= want:
		out.close()
		print("recorded ", skeleton.frames, " frames")
		quit(0)


func _idle(delta):
	if not out.is_open():
		return true
	idle += delta
	if idle_limit > 0 and skeleton.frames > 1 and idle > idle_limit:
		out.close()
		print("stream ended: ", skeleton.frames, " frames")
		quit(0)
	elif idle > timeout:
		out.close()
		printerr("no VMC frame for ", timeout, " s (got ", skeleton.frames, ")")
		quit(3)
	return false
