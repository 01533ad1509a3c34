// Reads one of our MCAP files the way Foxglove's apps do, for tests/ros/test_live.py (bag profile).
// Not our code: @mcap/core (MCAP records), @mcap/support (the chunk decompressors),
// @foxglove/rosmsg (ros2msg schema parser) and @foxglove/rosmsg2-serialization (CDR reader).
//
//   node bag_check.mjs --in FILE.mcap --out FILE.json
//
// Writes JSON: the header (profile, library), every schema (name, encoding, text), every channel
// (topic, message encoding, schema id, metadata), decode errors, and every message decoded with its
// channel's schema (topic, logTime as a decimal string, the message). Exit 0 once written, 1 if the
// file cannot be read as MCAP.
import { readFileSync, writeFileSync } from "node:fs";
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);
const { McapStreamReader } = require("@mcap/core");
const { loadDecompressHandlers } = require("@mcap/support");
const { parse } = require("@foxglove/rosmsg");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");

function option(name) {
  const i = process.argv.indexOf(name);
  return i >= 0 && i + 1 < process.argv.length ? process.argv[i + 1] : null;
}
const input = option("--in");
const out = option("--out");
if (!input || !out) {
  console.error("usage: node bag_check.mjs --in FILE.mcap --out FILE.json");
  process.exit(2);
}

function plain(value) {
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

const record = { header: null, schemas: [], channels: [], decodeErrors: [], messages: [] };
const schemas = new Map();
const readers = new Map();
const topics = new Map();
try {
  const reader = new McapStreamReader({ decompressHandlers: await loadDecompressHandlers(),
                                        validateCrcs: true });
  reader.append(new Uint8Array(readFileSync(input)));
  for (let rec = reader.nextRecord(); rec !== undefined; rec = reader.nextRecord()) {
    if (rec.type === "Header") {
      record.header = { profile: rec.profile, library: rec.library };
    } else if (rec.type === "Schema") {
      const text = new TextDecoder().decode(rec.data);
      schemas.set(rec.id, rec);
      record.schemas.push({ id: rec.id, name: rec.name, encoding: rec.encoding, text });
    } else if (rec.type === "Channel") {
      record.channels.push({ id: rec.id, topic: rec.topic, messageEncoding: rec.messageEncoding,
                             schemaId: rec.schemaId, metadata: Object.fromEntries(rec.metadata) });
      topics.set(rec.id, rec.topic);
      const schema = schemas.get(rec.schemaId);
      try {
        if (rec.messageEncoding !== "cdr" || !schema || schema.encoding !== "ros2msg") {
          throw new Error(`not cdr/ros2msg: ${rec.messageEncoding}/${schema?.encoding}`);
        }
        readers.set(rec.id, new MessageReader(
          parse(new TextDecoder().decode(schema.data), { ros2: true })));
      } catch (err) {
        record.decodeErrors.push({ topic: rec.topic, error: String(err) });
      }
    } else if (rec.type === "Message") {
      const msgReader = readers.get(rec.channelId);
      if (!msgReader) continue;
      try {
        record.messages.push({ topic: topics.get(rec.channelId), logTime: String(rec.logTime),
                               msg: plain(msgReader.readMessage(rec.data)) });
      } catch (err) {
        if (record.decodeErrors.length < 20) {
          record.decodeErrors.push({ topic: topics.get(rec.channelId), error: String(err) });
        }
      }
    }
  }
  if (!reader.done()) throw new Error("the MCAP stream did not end with its footer and magic");
} catch (err) {
  console.error(`bag_check: ${input}: ${err}`);
  process.exit(1);
}
writeFileSync(out, JSON.stringify(record));
