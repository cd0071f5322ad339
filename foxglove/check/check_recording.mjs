// Checks a Tandem recording the way the Foxglove app reads it: with
// @mcap/core's indexed and stream readers, every message against its
// channel's JSON schema (ajv, draft-07 as Foxglove's tools), /events against
// the official foxglove.Log schema from @foxglove/schemas, per-sample times,
// and the layout's Plot settings, each Plot path parsed by the message path
// syntax Foxglove documents and resolved to a field of its topic's schema.
//
//   node check_recording.mjs FILE.mcap LAYOUT.json VENDORED_LOG_SCHEMA.json
//
// Prints one JSON summary line; exits 1 naming every failed check.
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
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

/** Topics the loop writes once per tick (1 kHz by default). */
const PER_TICK = ["/master/state", "/slave/state", "/sync/error", "/slave/control", "/loop/timing"];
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
for (const [id, channel] of indexed.channelsById) {
  const schema = indexed.schemasById.get(channel.schemaId);
  if (schema.encoding !== "jsonschema" || channel.messageEncoding !== "json") {
    fail(`${channel.topic}: encodings ${schema.encoding}/${channel.messageEncoding}`);
  }
  const parsed = JSON.parse(new TextDecoder().decode(schema.data));
  validators.set(id, ajv.compile(parsed));
  schemasByTopic.set(channel.topic, parsed);
  topics.set(id, channel.topic);
}

const perTopic = new Map();
let messages = 0;
let publishAfterLog = 0;
let invalid = 0;
let eventsInvalid = 0;
for await (const message of indexed.readMessages()) {
  messages += 1;
  const topic = topics.get(message.channelId);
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
  if (message.publishTime > message.logTime) publishAfterLog += 1;
  if (!perTopic.has(topic)) perTopic.set(topic, []);
  perTopic.get(topic).push(message.logTime);
}
if (publishAfterLog > 0) fail(`${publishAfterLog} messages with publish_time > log_time`);

const distinctShare = {};
for (const topic of PER_TICK) {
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

console.log(JSON.stringify({ file, messages, streamed, invalid, eventsInvalid, publishAfterLog, distinctShare, failures }));
process.exit(failures.length ? 1 : 0);
