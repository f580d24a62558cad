# A Skeleton built from a sketch-express rig and posed live by VMC (OSC over UDP).
#
# rig_path: the JSON `sketchx bridge godot-rig --character C --out rig.json` writes (joint
# names, parents, rest transforms relative to the parent, in glTF = Godot axes: right-handed,
# Y up, metres). port: where `sketchx bridge vmc --target 127.0.0.1:PORT` sends.
#
# Each /VMC/Ext/Bone/Pos (name, position, rotation) is a joint's transform relative to its
# parent in Unity's axes (left-handed): this script mirrors X back, (x, y, z) -> (-x, y, z)
# and (qx, qy, qz, qw) -> (qx, -qy, -qz, qw), and sets the bone's pose so that
# rest * pose = that local transform. /VMC/Ext/OK ends a frame: signal `frame_applied(t)`;
# `complete` says whether every bone was set since the previous OK (a frame is several UDP
# datagrams, and UDP may drop one when the game stalls).
extends Skeleton

signal frame_applied(seconds)

export(String) var rig_path = "res://rig.json"
export(int) var port = 39539
export(String) var bind_address = "127.0.0.1"
# Bytes of datagrams held between two frames of the game (Godot's default, 64 KiB, is about
# 25 VMC frames of a 29-joint face: a stall of the game longer than that drops packets).
export(int) var recv_buffer = 1 << 22

var udp = PacketPeerUDP.new()
var bone_index = {}          # VMC bone name -> bone index
var frames = 0
var last_time = 0.0
var bones_in_frame = 0       # Bone/Pos messages since the last OK
var complete = false         # whether the last frame set every bone (UDP may lose a datagram)
var unknown_bones = {}


func _ready():
	var err = load_rig(rig_path)
	if err != OK:
		push_error("vmc_skeleton: cannot load rig %s (error %d)" % [rig_path, err])
		return
	err = udp.listen(port, bind_address, recv_buffer)
	if err != OK:
		push_error("vmc_skeleton: cannot listen on UDP %s:%d (error %d)" % [bind_address, port, err])


func load_rig(path):
	var f = File.new()
	var err = f.open(path, File.READ)
	if err != OK:
		return err
	var parsed = JSON.parse(f.get_as_text())
	f.close()
	if parsed.error != OK or typeof(parsed.result) != TYPE_DICTIONARY:
		return ERR_PARSE_ERROR
	clear_bones()
	bone_index.clear()
	for j in parsed.result["joints"]:           # parents come before their children
		var i = get_bone_count()
		add_bone(j["name"])
		if j["parent"] != null:
			set_bone_parent(i, bone_index[j["parent"]])
		set_bone_rest(i, _transform(j["rest_translation"], j["rest_rotation"]))
		bone_index[j["name"]] = i
	return OK


static func _transform(t, q):
	return Transform(Basis(Quat(q[0], q[1], q[2], q[3])), Vector3(t[0], t[1], t[2]))


func _process(_delta):
	poll()


# Read every datagram that has arrived; returns the number of frames completed.
func poll():
	var done = 0
	while udp.get_available_packet_count() > 0:
		done += _packet(udp.get_packet())
	return done


func _packet(bytes):
	var buf = StreamPeerBuffer.new()
	buf.big_endian = true                   # OSC numbers are big-endian
	buf.data_array = bytes
	return _element(buf, bytes.size())


# One OSC packet (a bundle or a message) of `size` bytes at the buffer's position.
func _element(buf, size):
	var start = buf.get_position()
	var done = 0
	var address = _string(buf)
	if address == "#bundle":
		buf.get_u64()                           # timetag (the bridge sends "immediately")
		while buf.get_position() < start + size:
			var n = buf.get_32()
			var at = buf.get_position()
			done += _element(buf, n)
			buf.seek(at + n)
		return done
	var tags = _string(buf)
	var args = []
	for k in range(1, tags.length()):
		var tag = tags[k]
		if tag == "s":
			args.append(_string(buf))
		elif tag == "f":
			args.append(buf.get_float())
		elif tag == "i":
			args.append(buf.get_32())
		else:
			return done                           # a type this receiver does not need
	return _message(address, args)


func _message(address, args):
	if address == "/VMC/Ext/Bone/Pos" and args.size() == 8:
		var i = bone_index.get(args[0], -1)
		if i < 0:
			unknown_bones[args[0]] = true
			return 0
		var local = _transform([-args[1], args[2], args[3]], [args[4], -args[5], -args[6], args[7]])
		set_bone_pose(i, get_bone_rest(i).affine_inverse() * local)
		bones_in_frame += 1
	elif address == "/VMC/Ext/T" and args.size() >= 1:
		last_time = args[0]
	elif address == "/VMC/Ext/OK":
		frames += 1
		complete = bones_in_frame == get_bone_count()
		bones_in_frame = 0
		emit_signal("frame_applied", last_time)
		return 1
	return 0


# An OSC string: bytes up to a NUL, padded to a multiple of 4.
static func _string(buf):
	var start = buf.get_position()
	var data = buf.data_array
	var end = start
	while end < data.size() and data[end] != 0:
		end += 1
	var s = data.subarray(start, end - 1).get_string_from_utf8() if end > start else ""
	buf.seek(start + ((end - start) / 4 + 1) * 4)
	return s
