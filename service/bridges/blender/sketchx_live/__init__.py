"""sketch-express live link: pose an armature from a running posing server, and bake the stream.

In the 3D viewport's sidebar (N), tab "sketchx": the server (``tcp://HOST:PORT``, or the ready
file ``sketchx serve --ready-file`` wrote), the character, the armature to drive (e.g. the one
File > Import > glTF made from ``sketchx export``), then Connect. Joints are matched to bones by
name; each pose is applied live (a ``bpy.app.timers`` timer calls :func:`receive_step`). Record
keeps every frame that arrives; Bake writes what was recorded into a new Action, one key per
scene frame at the scene's frame rate (the stream's source times, each frame holding the
latest pose at its time). Disconnect / Connect again (to the same or another server) at any
time. Connect unassigns the armature's active Action (the glTF importer assigns the file's
animation), which would otherwise put the bones back at its keys on every frame change. "Install dependencies" puts pyzmq and msgpack into Blender's Python (``deps.py``).
"""
bl_info = {
    "name": "sketch-express live link",
    "author": "sketch-express",
    "version": (1, 1, 0),
    "blender": (4, 0, 0),
    "location": "View3D > Sidebar > sketchx",
    "description": "Pose an armature live from a sketch-express posing server; bake the stream into an Action",
    "category": "Animation",
}

import math

import bpy

from . import deps

#: The live link's state (one connection per Blender session).
state = {"link": None, "map": None, "recording": None, "status": "not connected", "applied": 0,
         "armature": None, "unassigned": None}


def _settings(context=None):
    return (context or bpy.context).scene.sketchx_live


def connect(server: str, character: str, armature, timeout: float = 2.0, use_timer: bool = True) -> str:
    """Open the link (closing any open one), map joints to bones, apply the snapshot's pose."""
    disconnect()
    deps.add_to_path(deps.default_target())
    missing = deps.missing()
    if missing:
        raise RuntimeError(f"{', '.join(missing)} not importable: press 'Install dependencies' first")
    from .link import LiveLink
    from .rigmap import BoneMap
    if armature is None or armature.type != "ARMATURE":
        raise RuntimeError("choose an armature object to drive")
    link = LiveLink(server, character, timeout=timeout)
    try:
        bonemap = BoneMap(armature, link.snapshot)
    except Exception:
        link.close()
        raise
    if not bonemap.pairs:
        link.close()
        raise RuntimeError(f"no bone of {armature.name!r} is named like a joint of {character!r}")
    for _, bone in bonemap.pairs:
        armature.pose.bones[bone].rotation_mode = "QUATERNION"
    # An active Action (the glTF importer assigns the file's animation) would put the bones back
    # at its keys whenever the scene is evaluated at a frame: the live link takes its place.
    ad = armature.animation_data
    held = ad.action if ad is not None else None
    if held is not None:
        ad.action = None
    state.update(link=link, map=bonemap, armature=armature, applied=0, unassigned=held.name if held else None)
    bonemap.apply(link.snapshot.trs)
    if state["recording"] is not None:
        state["recording"].append(link.snapshot.frame())
    state["status"] = (f"connected to {server}: {character}, {len(bonemap.pairs)} bones"
                       + (f", {len(bonemap.unmatched)} joints without a bone" if bonemap.unmatched else "")
                       + (f"; action {held.name!r} unassigned" if held else ""))
    if use_timer and not bpy.app.timers.is_registered(_timer):
        bpy.app.timers.register(_timer, first_interval=0.0, persistent=True)
    return state["status"]


def disconnect() -> None:
    if bpy.app.timers.is_registered(_timer):
        bpy.app.timers.unregister(_timer)
    if state["link"] is not None:
        state["link"].close()
    state.update(link=None, map=None, armature=None, status="not connected")


def receive_step(max_frames=None) -> int:
    """Read what arrived, record it (when recording), pose the armature with the newest frame.

    Returns the number of frames read (0 when none or not connected). The timer calls it;
    headless scripts and tests call it themselves (timers do not run without an event loop).
    """
    link, bonemap = state["link"], state["map"]
    if link is None:
        return 0
    frames = link.receive(max_frames)
    if not frames:
        _when_quiet(link)
        return 0
    if any(f["snapshot"] for f in frames) and link.snapshot.joint_names != bonemap.joint_names:
        from .rigmap import BoneMap            # the rig changed: match the bones again
        bonemap = state["map"] = BoneMap(state["armature"], link.snapshot)
    if state["recording"] is not None:
        state["recording"].extend(frames)
    bonemap.apply(frames[-1]["trs"])
    state["applied"] += len(frames)
    state["status"] = f"live: {link.frames} frames, {link.gaps} missed, seq {link.seq}"
    return len(frames)


def _when_quiet(link) -> None:
    """A server that said nothing (not even its 1 s heartbeat) for ``link.quiet_after`` s: say so
    in the panel, and reconnect every ``quiet_after`` s until it answers (its pose applied at once)."""
    from .link import LinkError
    quiet = link.quiet_for()
    if quiet < link.quiet_after:
        return
    try:
        frame = link.reconnect()      # (each attempt restarts the quiet clock: one per QUIET_AFTER s)
    except LinkError as e:
        state["status"] = f"the server at {link.server} has said nothing for {quiet:.0f} s; reconnecting ({e})"
        return
    if link.snapshot.joint_names != state["map"].joint_names:
        from .rigmap import BoneMap
        state["map"] = BoneMap(state["armature"], link.snapshot)
    state["map"].apply(frame["trs"])
    state["status"] = f"reconnected to {link.server}"


def _timer():
    if state["link"] is None:
        return None
    try:
        receive_step()
    except Exception as e:  # keep Blender responsive; the panel shows what went wrong
        state["status"] = f"error: {type(e).__name__}: {e}"
    try:
        rate = max(1.0, float(_settings().rate))
    except (AttributeError, ReferenceError):
        rate = 60.0
    return 1.0 / rate


def bake(scene=None, name=None):
    """Write the recorded frames into a new Action on the armature; returns the Action.

    One key per scene frame from ``scene.frame_start``: scene frame k holds the newest recorded
    frame whose source time is at most k / fps after the first one's (fps = the scene's).
    """
    frames, bonemap, armature = state["recording"], state["map"], state["armature"]
    if not frames:
        raise RuntimeError("nothing recorded: press Record, then let the stream run")
    if bonemap is None:
        raise RuntimeError("not connected")
    scene = scene or bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base
    t0 = frames[0]["t"]
    count = int(math.floor((frames[-1]["t"] - t0) * fps + 1e-6)) + 1
    armature.animation_data_create()
    action = bpy.data.actions.new(name or f"sketchx-{state['link'].character if state['link'] else 'take'}")
    armature.animation_data.action = action
    pbones = armature.pose.bones
    i = 0
    for k in range(count):
        while i + 1 < len(frames) and frames[i + 1]["t"] - t0 <= k / fps + 1e-9:
            i += 1
        for bone, basis in bonemap.bases(frames[i]["trs"]).items():
            pb = pbones[bone]
            pb.matrix_basis = basis
            pb.keyframe_insert("location", frame=scene.frame_start + k, group=bone)
            pb.keyframe_insert("rotation_quaternion", frame=scene.frame_start + k, group=bone)
    state["recording"] = None
    scene.frame_end = max(scene.frame_end, scene.frame_start + count - 1)
    state["status"] = f"baked {count} frames into {action.name!r}"
    return action


# ----------------------------------------------------------------------------- UI
class SketchxLiveSettings(bpy.types.PropertyGroup):
    server: bpy.props.StringProperty(name="Server", default="tcp://127.0.0.1:5570",
                                     description="tcp://HOST:PORT of 'sketchx serve', or its --ready-file")
    character: bpy.props.StringProperty(name="Character", default="default")
    armature: bpy.props.PointerProperty(name="Armature", type=bpy.types.Object,
                                        poll=lambda self, obj: obj.type == "ARMATURE")
    rate: bpy.props.FloatProperty(name="Updates/s", default=60.0, min=1.0, max=1000.0,
                                  description="how often the live pose is read")


class SKETCHX_OT_install_dependencies(bpy.types.Operator):
    """Install pyzmq and msgpack into Blender's Python (pip, into the user's scripts/modules)"""
    bl_idname = "sketchx_live.install_dependencies"
    bl_label = "Install dependencies"
    target: bpy.props.StringProperty(name="Folder", default="", description="default: scripts/modules")
    force: bpy.props.BoolProperty(name="Reinstall", default=False)

    def execute(self, context):
        try:
            msg = deps.install(self.target or None, force=self.force)
        except RuntimeError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        state["status"] = msg
        self.report({"INFO"}, msg)
        return {"FINISHED"}


class SKETCHX_OT_connect(bpy.types.Operator):
    """Connect to the posing server and pose the armature live (again: reconnect)"""
    bl_idname = "sketchx_live.connect"
    bl_label = "Connect"

    def execute(self, context):
        s = _settings(context)
        try:
            msg = connect(s.server, s.character, s.armature)
        except Exception as e:  # LinkError, RuntimeError, zmq errors: say so, keep Blender running
            state["status"] = f"error: {e}"
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, msg)
        return {"FINISHED"}


class SKETCHX_OT_disconnect(bpy.types.Operator):
    """Close the connection (the pose stays)"""
    bl_idname = "sketchx_live.disconnect"
    bl_label = "Disconnect"

    def execute(self, context):
        disconnect()
        return {"FINISHED"}


class SKETCHX_OT_record(bpy.types.Operator):
    """Keep every frame that arrives from now on, for Bake"""
    bl_idname = "sketchx_live.record"
    bl_label = "Record"

    def execute(self, context):
        state["recording"] = []
        if state["link"] is not None:
            state["recording"].append(state["link"].snapshot.frame())
        state["status"] = "recording"
        return {"FINISHED"}


class SKETCHX_OT_bake(bpy.types.Operator):
    """Write the recorded frames into a new Action at the scene's frame rate"""
    bl_idname = "sketchx_live.bake"
    bl_label = "Bake"

    def execute(self, context):
        try:
            action = bake(context.scene)
        except RuntimeError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, f"baked into {action.name}")
        return {"FINISHED"}


class SKETCHX_PT_live(bpy.types.Panel):
    bl_label = "sketch-express live"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "sketchx"

    def draw(self, context):
        s = _settings(context)
        col = self.layout.column()
        if deps.missing():
            col.operator(SKETCHX_OT_install_dependencies.bl_idname, icon="IMPORT")
        col.prop(s, "server")
        col.prop(s, "character")
        col.prop(s, "armature")
        col.prop(s, "rate")
        row = col.row()
        row.operator(SKETCHX_OT_connect.bl_idname, text="Reconnect" if state["link"] else "Connect")
        row.operator(SKETCHX_OT_disconnect.bl_idname)
        row = col.row()
        row.operator(SKETCHX_OT_record.bl_idname, icon="REC")
        row.operator(SKETCHX_OT_bake.bl_idname, icon="ACTION")
        col.label(text=state["status"])


CLASSES = (SketchxLiveSettings, SKETCHX_OT_install_dependencies, SKETCHX_OT_connect, SKETCHX_OT_disconnect,
           SKETCHX_OT_record, SKETCHX_OT_bake, SKETCHX_PT_live)


@bpy.app.handlers.persistent
def _on_load(*_):
    disconnect()       # a new file: the armature being driven is gone


def register():
    deps.add_to_path(deps.default_target())
    for c in CLASSES:
        bpy.utils.register_class(c)
    bpy.types.Scene.sketchx_live = bpy.props.PointerProperty(type=SketchxLiveSettings)
    bpy.app.handlers.load_pre.append(_on_load)


def unregister():
    disconnect()
    if _on_load in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(_on_load)
    del bpy.types.Scene.sketchx_live
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
