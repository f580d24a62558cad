// CURVE options for a zeromq.js socket from ZeroMQ certificate files (docs/protocol.md,
// Security): the server's public certificate and this client's secret certificate, whose
// `public-key = "..."` / `secret-key = "..."` lines hold Z85 keys.
import { readFileSync } from "node:fs";

function keyOf(path, name) {
  const m = readFileSync(path, "utf8").match(new RegExp(`${name}\\s*=\\s*"([^"]{40})"`));
  if (!m) throw new Error(`${path}: no ${name}`);
  return m[1];
}

// {} without keys; else the three options every socket of the client takes.
export function curveOptions(serverKeyFile, clientKeyFile) {
  if (!serverKeyFile && !clientKeyFile) return {};
  if (!serverKeyFile || !clientKeyFile) throw new Error("--server-key and --client-key go together");
  return {
    curveServerKey: keyOf(serverKeyFile, "public-key"),
    curvePublicKey: keyOf(clientKeyFile, "public-key"),
    curveSecretKey: keyOf(clientKeyFile, "secret-key"),
  };
}
