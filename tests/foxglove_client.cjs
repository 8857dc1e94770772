// An independent Foxglove WebSocket client for tests/foxglove.rs and scripts/bench-console.sh: Foxglove's own
// @foxglove/ws-protocol client over `ws`, decoding ros2msg/cdr with @foxglove/rosmsg and
// @foxglove/rosmsg2-serialization (installed by scripts/node-tools.sh into target/node; run with NODE_PATH there).
//
//   node tests/foxglove_client.cjs ws://127.0.0.1:8765
//
// It subscribes to every channel the server advertises and decodes every message. It reads commands from stdin,
// one JSON object per line, and answers on stdout, one JSON object per line:
//   {"report": true}                         -> {"event":"report", "channels":[...], "services":[...],
//                                                "decoded":{topic: n}, "failed":{topic: n},
//                                                "samples":{topic: first decoded message},
//                                                "statuses":[the server's status messages: {level, message}]}
//   {"report": true, "payloads": true}       -> the same, and "payloads":{topic: [sha256[:16] of each message]}
//   {"call": NAME, "request": {...}}         -> {"event":"reply", "service": NAME, "ok": bool, "response": text}
//   {"quit": true}                           -> exits 0
// On SIGTERM, and when the server closes the connection, it prints one last report (the counts only).
// It also says {"event":"open"} once connected, {"event":"serverInfo", ...} and {"event":"error", ...}.
"use strict";

const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { parse: parseMessageDefinition } = require("@foxglove/rosmsg");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");
const WebSocket = require("ws");
const readline = require("readline");
const crypto = require("crypto");

const url = process.argv[2];
// Payload fingerprints kept per topic, to compare bytes with a recording.
const KEEP = 50000;

const json = (_, v) => (typeof v === "bigint" ? Number(v) : ArrayBuffer.isView(v) ? Array.from(v) : v);
const say = (obj) => process.stdout.write(JSON.stringify(obj, json) + "\n");
// A payload's fingerprint: the first 16 hex digits of its SHA-256.
const fingerprint = (bytes) => crypto.createHash("sha256").update(bytes).digest("hex").slice(0, 16);

const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });
const channels = new Map(); // id -> channel
const readers = new Map(); // channel id -> decode(bytes) -> object
const bySubscription = new Map(); // subscription id -> channel
const decoded = {};
const failed = {};
const payloads = {};
const samples = {};
const last = {};
const statuses = []; // the server's status messages ({level, message}; level 2 is an error), in order
const services = new Map(); // name -> id
const pending = new Map(); // call id -> service name
let nextCall = 1;

function readerFor(channel) {
  if (channel.encoding === "cdr" && channel.schemaEncoding === "ros2msg") {
    const reader = new MessageReader(parseMessageDefinition(channel.schema, { ros2: true }));
    return (bytes) => reader.readMessage(bytes);
  }
  if (channel.encoding === "json") {
    const text = new TextDecoder();
    return (bytes) => JSON.parse(text.decode(bytes));
  }
  return null;
}

client.on("open", () => say({ event: "open" }));
client.on("error", (e) => say({ event: "error", message: String(e && e.message ? e.message : e) }));
// When the server goes away (the demo of scripts/bench-console.sh ends), the counts as they stand, then Node exits.
client.on("close", () => {
  say({ event: "close" });
  say({ event: "report", decoded, failed });
});
// A refused subscription ("Unknown channel ID") or any other complaint of the server's, kept for the report.
client.on("status", (s) => statuses.push({ level: s.level, message: s.message }));
client.on("serverInfo", (info) => say({ event: "serverInfo", name: info.name, capabilities: info.capabilities, metadata: info.metadata }));
client.on("advertise", (list) => {
  for (const channel of list) {
    channels.set(channel.id, channel);
    try {
      readers.set(channel.id, readerFor(channel));
    } catch (e) {
      say({ event: "error", message: `schema of ${channel.topic}: ${e.message}` });
      readers.set(channel.id, null);
    }
    bySubscription.set(client.subscribe(channel.id), channel);
  }
});
client.on("unadvertise", (ids) => ids.forEach((id) => channels.delete(id)));
client.on("advertiseServices", (list) => list.forEach((s) => services.set(s.name, s.id)));
client.on("message", ({ subscriptionId, data }) => {
  const channel = bySubscription.get(subscriptionId);
  if (!channel) return;
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  const topic = channel.topic;
  const read = readers.get(channel.id);
  try {
    if (!read) throw new Error(`no decoder for ${channel.encoding}/${channel.schemaEncoding}`);
    const msg = read(bytes);
    decoded[topic] = (decoded[topic] || 0) + 1;
    if (!(topic in samples)) samples[topic] = msg;
    last[topic] = msg;
  } catch (e) {
    failed[topic] = (failed[topic] || 0) + 1;
  }
  const kept = payloads[topic] || (payloads[topic] = []);
  if (kept.length < KEEP) kept.push(fingerprint(bytes));
});
const answer = (serviceId, callId, ok, text) => {
  const service = pending.get(callId);
  pending.delete(callId);
  say({ event: "reply", service, ok, response: text });
};
client.on("serviceCallResponse", (r) => answer(r.serviceId, r.callId, true, new TextDecoder().decode(r.data)));
client.on("serviceCallFailure", (r) => answer(r.serviceId, r.callId, false, r.message));

// Stopped with SIGTERM (scripts/bench-console.sh): one last report of the counts, then exit.
process.on("SIGTERM", () => {
  say({ event: "report", decoded, failed });
  process.exit(0);
});

readline.createInterface({ input: process.stdin }).on("line", (line) => {
  const cmd = JSON.parse(line);
  if (cmd.quit) {
    client.close();
    process.exit(0);
  } else if (cmd.report) {
    say({
      event: "report",
      channels: [...channels.values()].map((c) => ({
        topic: c.topic, encoding: c.encoding, schemaName: c.schemaName, schemaEncoding: c.schemaEncoding || "", schema: c.schema,
      })),
      services: [...services.keys()],
      decoded, failed, samples, last, statuses,
      payloads: cmd.payloads ? payloads : undefined,
    });
  } else if (cmd.call) {
    const serviceId = services.get(cmd.call);
    if (serviceId === undefined) {
      say({ event: "reply", service: cmd.call, ok: false, response: "not advertised" });
      return;
    }
    const callId = nextCall++;
    pending.set(callId, cmd.call);
    const data = new TextEncoder().encode(JSON.stringify(cmd.request || {}));
    client.sendServiceCallRequest({ serviceId, callId, encoding: "json", data });
  }
});
