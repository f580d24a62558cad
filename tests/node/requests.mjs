// Requests and error replies against a posing server, written from docs/protocol.md alone.
//
// usage: node requests.mjs --commands EP --events EP [--server-key FILE --client-key FILE]
//
// Sends the requests below on a DEALER (and one on a REQ socket, one bad event on a PUSH),
// and prints one JSON object: {name: {ok, code, field, id, ...}} per request, for the test
// to hold against what the document says.
import { Dealer, Push, Request } from "zeromq";
import { decode, encode } from "@msgpack/msgpack";
import { curveOptions } from "./curvekeys.mjs";

function parseArgs(argv) {
  const a = {};
  for (let i = 0; i < argv.length; i += 2) a[argv[i].replace(/^--/, "")] = argv[i + 1];
  if (!a.commands || !a.events) throw new Error("--commands and --events are required");
  return a;
}

// msgpack by hand for what an encoder refuses to build: a map {v: 1, op: "status", id: 81,
// pad: <1,000 nested arrays>}.
function deepRequest() {
  const head = encode({ v: 1, op: "status", id: 81 });
  const mapHeader = 0x84; // fixmap of 4 entries instead of 3
  const pad = encode("pad");
  const deep = new Uint8Array(1001).fill(0x91);
  deep[1000] = 0xc0;
  return Buffer.concat([Buffer.from([mapHeader]), Buffer.from(head.subarray(1)), Buffer.from(pad), Buffer.from(deep)]);
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const curve = curveOptions(args["server-key"], args["client-key"]);
  const dealer = new Dealer({ receiveTimeout: 10000, linger: 0, ...curve });
  dealer.connect(args.commands);
  const out = {};

  // one raw body frame out, one reply body back (DEALER: no envelope either way)
  async function raw(name, bytes) {
    await dealer.send(bytes);
    const frames = await dealer.receive();
    const body = decode(frames[frames.length - 1]);
    const seq = body.snapshot ? body.snapshot.seq : undefined;
    if (body.snapshot) delete body.snapshot; // binary rig and positions: the test reads seq
    out[name] = { v: body.v, ok: body.ok, id: body.id ?? null, code: body.ok ? null : body.error.code,
      field: body.ok ? null : body.error.field, message: body.ok ? null : body.error.message, body, seq };
    return body;
  }
  const req = (name, fields) => raw(name, encode(fields));

  await req("status_first", { v: 1, op: "status", id: 1 });
  await req("snapshot_first", { v: 1, op: "snapshot", id: 2, character: "default" });
  await req("snapshot_int_character", { v: 1, op: "snapshot", id: 3, character: 123 });
  await req("snapshot_unknown_character", { v: 1, op: "snapshot", id: 4, character: "nobody" });
  await req("op_not_a_string", { v: 1, op: 5, id: 77 });
  await req("op_missing", { v: 1, id: 78 });
  await req("version_9", { v: 9, op: "status", id: 79 });
  await req("v_left_out", { op: "status", id: 80 });
  await req("unknown_op", { v: 1, op: "no_such_op", id: 82 });
  await raw("not_msgpack", Buffer.from([0xc1]));
  await raw("not_a_map", encode("status"));
  await raw("nested_too_deep", deepRequest());
  await req("too_large", { v: 1, op: "status", id: 83, pad: "x".repeat(70000) });
  await req("event_invalid_t", { v: 1, op: "event", id: 84, event: { kind: "sample", t: -1 } });
  await req("event_not_a_map", { v: 1, op: "event", id: 85, event: 5 });
  await req("event_stroke_beyond_int64", { v: 1, op: "event", id: 86, event: { kind: "sample", t: 0,
    stroke: 1e30, phase: "down", surface: "canvas", canvas: "brow_l", x: 0.2, y: 0.5 } });
  await req("load_character_path", { v: 1, op: "load_character", id: 87, spec: "/etc/hostname" });
  await req("record_on", { v: 1, op: "record", id: 88, on: true, path: "x.sxrec" });
  await req("event_down", { v: 1, op: "event", id: 89, event: { kind: "sample", t: 0.0, stroke: 1,
    phase: "down", surface: "canvas", canvas: "brow_l", x: 0.2, y: 0.5, source: "node" } });
  await req("event_move", { v: 1, op: "event", id: 90, event: { kind: "sample", t: 0.01, stroke: 1,
    phase: "move", surface: "canvas", canvas: "brow_l", x: 0.5, y: 0.7, source: "node" } });
  await req("event_up", { v: 1, op: "event", id: 91, event: { kind: "sample", t: 0.02, stroke: 1,
    phase: "up", surface: "canvas", canvas: "brow_l", x: 0.8, y: 0.5, source: "node" } });
  await req("event_out_of_order", { v: 1, op: "event", id: 92, event: { kind: "sample", t: 0.001,
    stroke: 2, phase: "down", surface: "canvas", canvas: "brow_l", x: 0.2, y: 0.5, source: "node" } });
  await req("save_pose", { v: 1, op: "save_pose", id: 93, character: "default", name: "node-pose" });
  await req("list_poses", { v: 1, op: "list_poses", id: 94, character: "default" });
  await req("clear_unknown_region", { v: 1, op: "clear_region", id: 95, character: "default", region: "nope" });

  // a REQ socket adds the empty delimiter itself; the reply comes back through it
  const r = new Request({ receiveTimeout: 10000, linger: 0, ...curve });
  r.connect(args.commands);
  await r.send(encode({ v: 1, op: "status", id: 96 }));
  const [rb] = await r.receive();
  out.req_socket = { ok: decode(rb).ok, id: decode(rb).id };
  r.close();

  // one bad event on the events socket: counted in status.rejected, never answered
  const push = new Push({ linger: 2000, ...curve });
  push.connect(args.events);
  await push.send(encode({ kind: "sample", t: 0, character: "default", stroke: "one" }));
  let last;
  for (let i = 0; i < 100; i++) {
    last = await req("status_last", { v: 1, op: "status", id: 97 });
    if ((last.rejected.invalid ?? 0) >= 1) break;
    await new Promise((res) => setTimeout(res, 50));
  }

  // numbered events (n: 0, 1, 2, ... per character and source): 3 and 4 are never sent, so
  // the server counts them in status.counters.events_lost; then n = 0 again, as a restarted
  // sender does: nothing more is lost
  const numbers = [0, 1, 2, 5, 6, 0, 1];
  for (let i = 0; i < numbers.length; i++) {
    await push.send(encode({ kind: "command", command: "reset", t: 100 + i, character: "default",
      source: "node-numbered", n: numbers[i] }));
  }
  for (let i = 0; i < 100; i++) {
    last = await req("status_numbered", { v: 1, op: "status", id: 98 });
    if (last.counters.events >= 1 + numbers.length) break;
    await new Promise((res) => setTimeout(res, 50));
  }
  push.close();
  dealer.close();
  console.log(JSON.stringify(out));
}

main().catch((e) => {
  console.error(e.stack || String(e));
  process.exit(1);
});
