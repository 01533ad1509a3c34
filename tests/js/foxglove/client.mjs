// Independent Foxglove WebSocket client for the tests of `hrsg run --live` (tests/ros/test_live.py).
// Not our implementation of the protocol: @foxglove/ws-protocol (client), ws (WebSocket),
// @foxglove/rosmsg (ros2msg schema parser) and @foxglove/rosmsg2-serialization (CDR reader).
//
//   node client.mjs --url ws://127.0.0.1:PORT --out FILE [--mode read|stall] [--connect-timeout S]
//                   [--playback AFTER]
//
// Connects (retrying until --connect-timeout), records the server info and every advertised
// channel with its schema, subscribes to all of them and, with --mode read, decodes every message
// (CDR with the channel's ros2msg schema, or JSON). With --mode stall it subscribes and then stops
// reading the socket (a client that never reads). With --playback AFTER (read mode; `hrsg view`):
// once AFTER /hrsg/measurement messages arrived it pauses, waits 1 s and for the message at the
// paused position, then resumes at 100x with a seek back to halfway between the start of the data
// and the paused position, and records every PlaybackState. @foxglove/ws-protocol 0.8.0 (the newest on npm) has no playback-control
// messages: this script writes the PlaybackControlRequest (client binary opcode 3) and reads the
// PlaybackState (server binary opcode 5) itself, in foxglove-sdk's layout (little endian):
// request = op u8, command u8 (0 play, 1 pause), speed f32, had_seek u8, seek_time u64,
// request_id_len u32, request_id; state = op u8, status u8 (0 playing, 1 paused, 2 buffering,
// 3 ended), current_time u64, speed f32, did_seek u8, request_id_len u32, request_id.
// Times are kept as decimal strings (exact ns). When the server closes the connection it writes
// FILE (JSON: serverInfo, channels, statuses, decode errors, messages) and exits 0; exit 1 if it
// never connected.
import { writeFileSync } from "node:fs";
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);   // the @foxglove packages are CommonJS
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { parse } = require("@foxglove/rosmsg");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");
const WebSocket = require("ws");

function option(name, fallback) {
  const i = process.argv.indexOf(name);
  return i >= 0 && i + 1 < process.argv.length ? process.argv[i + 1] : fallback;
}
const SUBPROTOCOL = "foxglove.sdk.v1";
const url = option("--url", "ws://127.0.0.1:8765");
const out = option("--out", null);
const mode = option("--mode", "read");
const connectTimeoutS = Number(option("--connect-timeout", "60"));
const playbackAfter = option("--playback", null) === null ? null : Number(option("--playback"));
if (!out || !["read", "stall"].includes(mode)) {
  console.error("usage: node client.mjs --url URL --out FILE [--mode read|stall]");
  process.exit(2);
}

function plain(value) {
  // JSON-ready copy: bigint -> number, non-finite floats -> "NaN" / "Infinity" / "-Infinity"
  if (typeof value === "bigint") return Number(value);
  if (typeof value === "number" && !Number.isFinite(value)) return String(value);
  if (Array.isArray(value) || ArrayBuffer.isView(value)) return Array.from(value, plain);
  if (value && typeof value === "object") {
    const o = {};
    for (const [k, v] of Object.entries(value)) o[k] = plain(v);
    return o;
  }
  return value;
}

const record = { url, mode, serverInfo: null, channels: [], statuses: [], decodeErrors: [],
                 advertiseRefused: null, messages: [], received: 0, connectedAt: null,
                 playbackStates: [], playbackRequests: [] };
const deadline = Date.now() + connectTimeoutS * 1000;

function finish(code) {
  writeFileSync(out, JSON.stringify(record));
  process.exit(code);
}

function connect() {
  // foxglove-sdk servers accept only the subprotocol "foxglove.sdk.v1" (the v1 protocol of
  // @foxglove/ws-protocol under the SDK's name; FoxgloveClient does not check the name)
  const ws = new WebSocket(url, [SUBPROTOCOL]);
  let opened = false;
  ws.on("error", () => {
    if (!opened) {
      if (Date.now() > deadline) finish(1);
      setTimeout(connect, 50);
    }
  });
  ws.on("open", () => {
    opened = true;
    record.connectedAt = Date.now();
  });
  const client = new FoxgloveClient({ ws });
  let measurements = 0;
  let script = playbackAfter === null ? "done" : "waiting";
  let pausedAt = null;
  let latestLogTime = -1n;
  function request(command, speed, seekNs, id) {
    const idBytes = Buffer.from(id, "utf8");
    const buf = Buffer.alloc(1 + 1 + 4 + 1 + 8 + 4 + idBytes.length);
    let o = buf.writeUInt8(3, 0);
    o = buf.writeUInt8(command === "play" ? 0 : 1, o);
    o = buf.writeFloatLE(speed, o);
    o = buf.writeUInt8(seekNs === null ? 0 : 1, o);
    o = buf.writeBigUInt64LE(seekNs === null ? 0n : seekNs, o);
    o = buf.writeUInt32LE(idBytes.length, o);
    idBytes.copy(buf, o);
    record.playbackRequests.push({ id, command, speed, seekTime: seekNs === null ? null
                                   : String(seekNs), afterMessages: record.messages.length });
    ws.send(buf);
  }
  ws.on("message", (data, isBinary) => {
    if (!isBinary) return;
    const buf = Buffer.from(data instanceof ArrayBuffer ? new Uint8Array(data) : data);
    if (buf.length < 19 || buf.readUInt8(0) !== 5) return;
    const idLen = buf.readUInt32LE(15);
    const state = { status: buf.readUInt8(1), currentTime: String(buf.readBigUInt64LE(2)),
                    speed: buf.readFloatLE(10), didSeek: buf.readUInt8(14) !== 0,
                    requestId: buf.subarray(19, 19 + idLen).toString("utf8"),
                    afterMessages: record.messages.length };
    record.playbackStates.push(state);
    if (script === "pausing" && state.requestId === "pause-1") {
      script = "paused";
      pausedAt = BigInt(state.currentTime);
      const since = Date.now();
      // resume 1 s after the pause, once the message at the paused position has arrived
      // (then nothing sent before the pause is still on its way; give up waiting after 30 s)
      const timer = setInterval(() => {
        const waited = Date.now() - since;
        if (waited < 1000 || (latestLogTime < pausedAt && waited < 30000)) return;
        clearInterval(timer);
        const start = BigInt(record.serverInfo.dataStartTime.sec) * 1000000000n
          + BigInt(record.serverInfo.dataStartTime.nsec);
        script = "resuming";
        request("play", 100, start + (pausedAt - start) / 2n, "resume-1");
      }, 20);
    }
  });
  const bySubscription = new Map();
  client.on("serverInfo", (info) => {
    record.serverInfo = info;
  });
  client.on("status", (s) => record.statuses.push({ level: s.level, message: s.message }));
  client.on("advertise", (channels) => {
    for (const ch of channels) {
      record.channels.push({ id: ch.id, topic: ch.topic, encoding: ch.encoding,
                             schemaName: ch.schemaName, schemaEncoding: ch.schemaEncoding,
                             schema: ch.schema });
      let decode;
      try {
        if (ch.encoding === "cdr" && ch.schemaEncoding === "ros2msg") {
          const reader = new MessageReader(parse(ch.schema, { ros2: true }));
          decode = (data) => reader.readMessage(data);
        } else if (ch.encoding === "json") {
          const text = new TextDecoder();
          decode = (data) => JSON.parse(text.decode(data));
        } else {
          throw new Error(`no decoder for ${ch.encoding}/${ch.schemaEncoding}`);
        }
      } catch (err) {
        record.decodeErrors.push({ topic: ch.topic, error: String(err) });
        continue;
      }
      bySubscription.set(client.subscribe(ch.id), { topic: ch.topic, decode });
    }
    if (mode === "stall") {
      ws._socket.pause();   // subscribed, and from here on never reads the socket
      setInterval(() => {}, 1000);   // a paused socket does not keep node's event loop alive
    } else if (record.advertiseRefused === null) {
      // read-only check: a client channel would let us publish into the graph
      try {
        client.advertise({ topic: "/hrsg/valve_command", encoding: "cdr",
                           schemaName: "hrsg_msgs/msg/ValveCommand" });
        record.advertiseRefused = false;
      } catch (err) {
        record.advertiseRefused = String(err);
      }
    }
  });
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    record.received += 1;
    const sub = bySubscription.get(subscriptionId);
    if (!sub) return;
    if (sub.topic === "/hrsg/measurement") measurements += 1;
    if (BigInt(timestamp) > latestLogTime) latestLogTime = BigInt(timestamp);
    if (script === "waiting" && measurements >= playbackAfter) {
      script = "pausing";
      request("pause", 50, null, "pause-1");
    }
    try {
      record.messages.push({ topic: sub.topic, logTime: Number(timestamp),
                             logTimeText: String(timestamp), msg: plain(sub.decode(data)) });
    } catch (err) {
      if (record.decodeErrors.length < 20) {
        record.decodeErrors.push({ topic: sub.topic, error: String(err) });
      }
    }
  });
  client.on("close", () => {
    if (opened) finish(0);
  });
}

process.on("SIGTERM", () => finish(0));
process.on("SIGINT", () => finish(0));
connect();
