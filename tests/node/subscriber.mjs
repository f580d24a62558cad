// A posing-server subscriber in Node.js, written from docs/protocol.md alone.
//
// usage: node subscriber.mjs --poses EP --commands EP [--character NAME] [--count N]
//                            [--timeout-ms MS] [--ready-file FILE]
//                            [--server-key FILE --client-key FILE]   (a CURVE server) [--local]
//
// Subscribes first, then takes a snapshot (Clone pattern), then prints one JSON line per
// new pose frame: {"seq", "t", "ts", "changed", "positions": [[x, y, z], ...]}. The first
// line is {"snapshot": {...}}. With --local it subscribes to the frames with local
// transforms (topic trs/<character>, layout p3q4t3q4) and each line also has
// "rotations" (world), "local_translations" and "local_rotations" (x y z w). Exits 0 after --count frames, 3 when no frame came within
// --timeout-ms. With --ready-file it writes the file once it is subscribed and has the
// snapshot (so a test can start sending).
import { writeFileSync } from "node:fs";
import { Dealer, Subscriber } from "zeromq";
import { decode, encode } from "@msgpack/msgpack";
import { curveOptions } from "./curvekeys.mjs";

function parseArgs(argv) {
  const a = { character: "default", count: 1, timeoutMs: 5000, readyFile: null, local: false };
  for (let i = 0; i < argv.length; i += 2) {
    const [k, v] = [argv[i], argv[i + 1]];
    if (k === "--local") { a.local = true; i -= 1; continue; }
    if (k === "--poses") a.poses = v;
    else if (k === "--commands") a.commands = v;
    else if (k === "--character") a.character = v;
    else if (k === "--count") a.count = Number(v);
    else if (k === "--timeout-ms") a.timeoutMs = Number(v);
    else if (k === "--ready-file") a.readyFile = v;
    else if (k === "--server-key") a.serverKey = v;
    else if (k === "--client-key") a.clientKey = v;
    else throw new Error(`unknown argument ${k}`);
  }
  if (!a.poses || !a.commands) throw new Error("--poses and --commands are required");
  return a;
}

// Little-endian float32 joint data -> [[x, y, z], ...] (protocol: J x 3 <f4, rig order).
function positionsOf(bytes, joints) {
  if (bytes.length !== joints * 12) throw new Error(`expected ${joints * 12} bytes, got ${bytes.length}`);
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const out = [];
  for (let j = 0; j < joints; j++) {
    out.push([0, 1, 2].map((k) => view.getFloat32((j * 3 + k) * 4, true)));
  }
  return out;
}

// Layout p3q4t3q4: per joint 14 little-endian float32 -- world position (3), world rotation
// (4), translation relative to the parent (3), rotation relative to the parent (4).
function transformsOf(bytes, joints) {
  if (bytes.length !== joints * 56) throw new Error(`expected ${joints * 56} bytes, got ${bytes.length}`);
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const take = (j, from, n) => Array.from({ length: n }, (_, k) => view.getFloat32((j * 14 + from + k) * 4, true));
  const out = { positions: [], rotations: [], local_translations: [], local_rotations: [] };
  for (let j = 0; j < joints; j++) {
    out.positions.push(take(j, 0, 3));
    out.rotations.push(take(j, 3, 4));
    out.local_translations.push(take(j, 7, 3));
    out.local_rotations.push(take(j, 10, 4));
  }
  return out;
}

// One pose frame's joint data, by the header's layout (unknown layouts are skipped).
function jointsOf(h, payload) {
  if (h.layout === "p3") return { positions: positionsOf(payload, h.joints) };
  if (h.layout === "p3q4t3q4") return transformsOf(payload, h.joints);
  return null;
}

let requestId = 0;
async function request(dealer, op, fields) {
  const id = ++requestId;
  await dealer.send(encode({ v: 1, op, id, ...fields }));
  for (;;) {
    const frames = await dealer.receive();
    const body = decode(frames[frames.length - 1]);
    if (body.id !== id) continue;
    if (!body.ok) throw new Error(`${op}: ${body.error.code}: ${body.error.message}`);
    return body;
  }
}

async function snapshot(dealer, character) {
  const snap = (await request(dealer, "snapshot", { character })).snapshot;
  const joints = snap.rig.joint_names.length;
  return { ...snap, joints, positions: positionsOf(snap.positions, joints) };
}

// Wait (bounded) until the SUB connection's handshake is done, so the snapshot taken next
// covers every frame this subscriber could have missed (docs/protocol.md, late joiners).
async function handshake(socket, ms) {
  const events = socket.events;
  let timer;
  const timeout = new Promise((resolve) => { timer = setTimeout(() => resolve(false), ms); });
  const seen = (async () => {
    try {
      for (;;) {
        const ev = await events.receive();
        if (ev.type === "handshake") return true;
      }
    } catch {
      return false;
    }
  })();
  const ok = await Promise.race([seen, timeout]);
  clearTimeout(timer);
  events.close();
  return ok;
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const topic = `${args.local ? "trs" : "pose"}/${args.character}`;
  const curve = curveOptions(args.serverKey, args.clientKey);
  const sub = new Subscriber({ receiveTimeout: args.timeoutMs, linger: 0, ...curve });
  sub.subscribe(topic); // subscribe first, then snapshot
  const connected = handshake(sub, 2000);
  sub.connect(args.poses);
  await connected;
  const dealer = new Dealer({ receiveTimeout: args.timeoutMs, linger: 0, ...curve });
  dealer.connect(args.commands);

  let snap = await snapshot(dealer, args.character);
  let seq = snap.seq;
  let gaps = 0;
  console.log(JSON.stringify({ snapshot: { seq, epoch: snap.epoch, rig: snap.rig.rig,
    joint_names: snap.rig.joint_names, parents: snap.rig.parents, positions: snap.positions } }));
  if (args.readyFile) writeFileSync(args.readyFile, "ready\n");

  let received = 0;
  while (received < args.count) {
    let frames;
    try {
      frames = await sub.receive();
    } catch (e) {
      if (e.code === "EAGAIN") {
        console.error(`no pose within ${args.timeoutMs} ms (got ${received} of ${args.count})`);
        process.exitCode = 3;
        break;
      }
      throw e;
    }
    if (frames.length !== 3) continue;
    const [topicFrame, headerFrame, payload] = frames;
    if (topicFrame.toString("utf8") !== topic) continue; // prefix match of another name
    const h = decode(headerFrame);
    if (h.v !== 1) continue;
    if (h.epoch !== snap.epoch || h.type === "rig" || (h.type === "hb" && h.seq > seq) ||
        (h.type === "pose" && h.rig !== snap.rig.rig)) {
      snap = await snapshot(dealer, args.character);
      seq = snap.seq;
      if (h.type !== "pose" || h.seq <= seq || h.rig !== snap.rig.rig) continue;
    }
    if (h.type !== "pose" || h.seq <= seq) continue;
    const joints = jointsOf(h, payload);
    if (joints === null) continue;
    if (h.seq > seq + 1) gaps += h.seq - seq - 1;
    seq = h.seq;
    received += 1;
    console.log(JSON.stringify({ seq: h.seq, t: h.t, ts: h.ts, changed: h.changed, gaps, ...joints }));
  }
  sub.close();
  dealer.close();
}

main().catch((e) => {
  console.error(e.stack || String(e));
  process.exit(1);
});
