// Checks a Tandem recording the way the Foxglove app reads it: with
// @mcap/core's indexed and stream readers, every message against its
// channel's JSON schema (ajv, draft-07 as Foxglove's tools) or, for a
// protobuf channel (format v2), decoded as Foxglove's viewers decode it
// (@mcap/support's protobufFromBinaryDescriptor of the channel's descriptor
// set, then decode and toObject({ defaults: true })) with every field of
// its type on the wire, /events against
// the official foxglove.Log schema from @foxglove/schemas, per-sample times,
// and the layout's Plot settings, each Plot path parsed by the message path
// syntax Foxglove documents and resolved to a field of its topic's schema.
//
//   node check_recording.mjs FILE.mcap LAYOUT.json VENDORED_LOG_SCHEMA.json
//
// Prints one JSON summary line; exits 1 naming every failed check.
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { protobufFromBinaryDescriptor } from "@mcap/support";
import { Log as officialLog } from "@foxglove/schemas/jsonschema.js";
import Ajv from "ajv";
import { decompress } from "fzstd";
import { readFileSync } from "node:fs";
import { parseMessagePath, unresolved } from "./message_path.mjs";

const [file, layoutFile, vendoredLogFile] = process.argv.slice(2);
if (!file || !layoutFile || !vendoredLogFile) {
  console.error("usage: check_recording.mjs FILE.mcap LAYOUT.json VENDORED_LOG_SCHEMA.json");
  process.exit(2);
}

/** Topics the loop writes once per tick (1 kHz by default): v1's and v2's. */
const PER_TICK_V1 = ["/master/state", "/slave/state", "/sync/error", "/slave/control", "/loop/timing"];
const PER_TICK_V2 = ["/master/tick", "/slave/tick"];
/** Plot panel settings Foxglove knows (Foxglove SDK PlotConfig, camelCase). */
const PLOT_KEYS = new Set([
  "foxglovePanelTitle", "paths", "showXAxisLabels", "showYAxisLabels", "showLegend",
  "legendDisplay", "showPlotValuesInLegend", "isSynced", "xAxisVal", "xAxisPath",
  "sidebarDimension", "minYValue", "maxYValue", "minXValue", "maxXValue",
  "followingViewWidth", "timeWindowMode", "playbackBarPosition", "axisScalesMode",
]);

const failures = [];
const fail = (text) => failures.push(text);
const decompressHandlers = { zstd: (buffer) => decompress(buffer) };
const bytes = readFileSync(file);

const readable = {
  size: async () => BigInt(bytes.byteLength),
  read: async (offset, size) => bytes.subarray(Number(offset), Number(offset + size)),
};
const indexed = await McapIndexedReader.Initialize({ readable, decompressHandlers });

const ajv = new Ajv({ allErrors: true, strict: false });
const officialValidator = ajv.compile(officialLog);
const validators = new Map();
const topics = new Map();
const schemasByTopic = new Map();
/** A protobuf type's fields as the JSON-schema shape the path check walks. */
function shapeOf(type) {
  const properties = {};
  for (const field of type.fieldsArray) {
    field.resolve();
    properties[field.name] = field.resolvedType?.fieldsArray ? shapeOf(field.resolvedType) : { type: field.type };
  }
  return { type: "object", properties };
}

/** The fields of `type` (nested ones too) missing from a decoded message. */
function missingFields(type, value, prefix = "") {
  const missing = [];
  for (const field of type.fieldsArray) {
    if (!(field.name in value)) missing.push(prefix + field.name);
    else if (field.resolvedType?.fieldsArray) {
      missing.push(...missingFields(field.resolvedType, value[field.name], `${prefix}${field.name}.`));
    }
  }
  return missing;
}

const decoders = new Map();
for (const [id, channel] of indexed.channelsById) {
  const schema = indexed.schemasById.get(channel.schemaId);
  topics.set(id, channel.topic);
  if (schema.encoding === "protobuf" && channel.messageEncoding === "protobuf") {
    const type = protobufFromBinaryDescriptor(schema.data).lookupType(schema.name);
    decoders.set(id, (data) => {
      const message = type.decode(data);
      const missing = missingFields(type, type.toObject(message));
      return { value: type.toObject(message, { defaults: true }), missing };
    });
    schemasByTopic.set(channel.topic, shapeOf(type));
    continue;
  }
  if (schema.encoding !== "jsonschema" || channel.messageEncoding !== "json") {
    fail(`${channel.topic}: encodings ${schema.encoding}/${channel.messageEncoding}`);
  }
  const parsed = JSON.parse(new TextDecoder().decode(schema.data));
  validators.set(id, ajv.compile(parsed));
  schemasByTopic.set(channel.topic, parsed);
}

const perTopic = new Map();
let messages = 0;
let publishAfterLog = 0;
let invalid = 0;
let eventsInvalid = 0;
let protobufMessages = 0;
for await (const message of indexed.readMessages()) {
  messages += 1;
  const topic = topics.get(message.channelId);
  const decode = decoders.get(message.channelId);
  if (decode) {
    const { missing } = decode(message.data);
    if (missing.length > 0) {
      invalid += 1;
      if (invalid <= 3) fail(`${topic}: fields not on the wire: ${missing.join(", ")}`);
    }
    protobufMessages += 1;
  } else {
    const value = JSON.parse(new TextDecoder().decode(message.data));
    const validate = validators.get(message.channelId);
    if (!validate(value)) {
      invalid += 1;
      if (invalid <= 3) fail(`${topic}: ${JSON.stringify(validate.errors)}`);
    }
    if (topic === "/events" && !officialValidator(value)) {
      eventsInvalid += 1;
      if (eventsInvalid <= 3) fail(`/events vs official foxglove.Log: ${JSON.stringify(officialValidator.errors)}`);
    }
  }
  if (message.publishTime > message.logTime) publishAfterLog += 1;
  if (!perTopic.has(topic)) perTopic.set(topic, []);
  perTopic.get(topic).push(message.logTime);
}
if (publishAfterLog > 0) fail(`${publishAfterLog} messages with publish_time > log_time`);

const distinctShare = {};
const perTick = PER_TICK_V2.some((topic) => perTopic.has(topic)) ? PER_TICK_V2 : PER_TICK_V1;
for (const topic of perTick) {
  const times = perTopic.get(topic) ?? [];
  const share = times.length === 0 ? 0 : new Set(times.map(String)).size / times.length;
  distinctShare[topic] = Number(share.toFixed(5));
  if (share < 0.99) fail(`${topic}: only ${(100 * share).toFixed(1)} % distinct log times of ${times.length}`);
}
for (const [topic, times] of perTopic) {
  // The indexed reader yields in log-time order; the file's own order is
  // checked by the stream reader below.
  for (let k = 1; k < times.length; k++) {
    if (times[k] < times[k - 1]) {
      fail(`${topic}: log time goes backwards at message ${k}`);
      break;
    }
  }
}

// The stream reader (what Foxglove uses for a file it cannot seek) must read
// the same number of messages, each channel in log-time order as written.
const stream = new McapStreamReader({ decompressHandlers });
stream.append(bytes);
let streamed = 0;
const lastInFile = new Map();
for (let record; (record = stream.nextRecord()); ) {
  if (record.type !== "Message") continue;
  streamed += 1;
  const last = lastInFile.get(record.channelId);
  if (last !== undefined && record.logTime < last) {
    fail(`channel ${record.channelId}: written out of log-time order`);
  }
  lastInFile.set(record.channelId, record.logTime);
}
if (streamed !== messages) fail(`stream reader read ${streamed} messages, indexed ${messages}`);

const vendored = JSON.parse(readFileSync(vendoredLogFile, "utf8"));
if (JSON.stringify(vendored) !== JSON.stringify(officialLog)) {
  fail(`${vendoredLogFile} differs from @foxglove/schemas' foxglove.Log`);
}

const layout = JSON.parse(readFileSync(layoutFile, "utf8"));
for (const [id, panel] of Object.entries(layout.configById)) {
  if (!panel.foxglovePanelTitle) fail(`layout ${id}: no foxglovePanelTitle`);
  if (!id.startsWith("Plot!")) continue;
  for (const key of Object.keys(panel)) {
    if (!PLOT_KEYS.has(key)) fail(`layout ${id}: unknown Plot key ${key}`);
  }
  for (const { value } of panel.paths ?? []) {
    const path = parseMessagePath(value);
    const why = path ? unresolved(path, schemasByTopic) : "not a message path";
    if (why) fail(`layout ${id}: path ${JSON.stringify(value)}: ${why}`);
  }
}

console.log(JSON.stringify({ file, messages, protobufMessages, streamed, invalid, eventsInvalid, publishAfterLog, distinctShare, failures }));
process.exit(failures.length ? 1 : 0);
