// Load a .glb with three.js's GLTFLoader under Node (no browser, no textures needed) and print one
// JSON object describing what three.js made of it:
//   skinnedMeshes        number of THREE.SkinnedMesh objects in the scene
//   bones                bone count of the (first) skinned mesh's skeleton
//   boneNames            the skeleton's bone names, in skeleton order
//   clips                number of animation clips; tracks: track count of the first clip
//   trackNames           the first clip's track names ("<node>.position", ...)
//   duration             the first clip's duration (s)
//   positionTracks       {"<node>": {"first": [x, y, z], "last": [x, y, z], "times": n}} for each
//                        ".position" track (three.js keeps the file's float32 values)
//   boneWorldAtEnd       {"<bone>": [x, y, z]}: bone world positions after an AnimationMixer played
//                        the clip to its last time (three.js's own animation evaluation)
//   skinnedVerticesAtEnd [[x, y, z], ...]: SkinnedMesh.getVertexPosition (three.js's CPU skinning)
//                        of the vertex indices given by --vertices at that time
//   morphAtEnd           {"<mesh>": {"<target name>": influence}} of every mesh with morph targets
//                        after the mixer played the clip to its last time (three.js's own morph
//                        weight animation; names from the mesh's extras.targetNames)
// Usage: node three_load.mjs FILE.glb [--vertices 0,10,20]
// Exits 1 (message on stderr) when the file cannot be read or GLTFLoader reports an error.
import { readFile } from "node:fs/promises";
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";

const args = process.argv.slice(2);
const file = args[0];
const vi = args.indexOf("--vertices");
const vertexIndices = vi >= 0 && args[vi + 1] ? args[vi + 1].split(",").map(Number) : [];
if (!file) {
  process.stderr.write("usage: node three_load.mjs FILE.glb [--vertices i,j,k]\n");
  process.exit(2);
}

const bytes = await readFile(file);
const arrayBuffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);

const gltf = await new Promise((resolve, reject) =>
  new GLTFLoader().parse(arrayBuffer, "", resolve, (err) => reject(err)),
).catch((err) => {
  process.stderr.write(`GLTFLoader: ${err && err.stack ? err.stack : err}\n`);
  process.exit(1);
});

const skinned = [];
gltf.scene.traverse((o) => {
  if (o.isSkinnedMesh) skinned.push(o);
});
const skeleton = skinned.length ? skinned[0].skeleton : null;
const clip = gltf.animations[0];

const positionTracks = {};
for (const track of clip ? clip.tracks : []) {
  if (!track.name.endsWith(".position")) continue;
  const n = track.values.length / 3;
  positionTracks[track.name.slice(0, -".position".length)] = {
    first: Array.from(track.values.slice(0, 3)),
    last: Array.from(track.values.slice(3 * (n - 1))),
    times: track.times.length,
  };
}

const morphAtEnd = {};
if (clip) {
  const mixer = new THREE.AnimationMixer(gltf.scene);
  const action = mixer.clipAction(clip);
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();
  mixer.setTime(clip.duration);
  gltf.scene.traverse((o) => {
    if (!o.isMesh || !o.morphTargetDictionary) return;
    const out = (morphAtEnd[o.name] = {});
    for (const [name, k] of Object.entries(o.morphTargetDictionary)) out[name] = o.morphTargetInfluences[k];
  });
}

const boneWorldAtEnd = {};
const skinnedVerticesAtEnd = [];
if (clip && skeleton) {
  const mixer = new THREE.AnimationMixer(gltf.scene);
  const action = mixer.clipAction(clip);
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();
  mixer.setTime(clip.duration);
  gltf.scene.updateMatrixWorld(true);
  skeleton.update();
  const p = new THREE.Vector3();
  for (const bone of skeleton.bones) boneWorldAtEnd[bone.name] = bone.getWorldPosition(p).toArray();
  const mesh = skinned[0];
  for (const i of vertexIndices) {
    // getVertexPosition skins in the mesh's local space; the mesh node has no transform of its own
    skinnedVerticesAtEnd.push(mesh.getVertexPosition(i, new THREE.Vector3()).applyMatrix4(mesh.matrixWorld).toArray());
  }
}

process.stdout.write(
  JSON.stringify({
    three: THREE.REVISION,
    skinnedMeshes: skinned.length,
    bones: skeleton ? skeleton.bones.length : 0,
    boneNames: skeleton ? skeleton.bones.map((b) => b.name) : [],
    clips: gltf.animations.length,
    tracks: clip ? clip.tracks.length : 0,
    trackNames: clip ? clip.tracks.map((t) => t.name) : [],
    duration: clip ? clip.duration : 0,
    positionTracks,
    boneWorldAtEnd,
    skinnedVerticesAtEnd,
    morphAtEnd,
  }) + "\n",
);
