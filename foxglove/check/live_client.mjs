// A third-party client of the Foxglove WebSocket protocol
// (@foxglove/ws-protocol over `ws`), as the Foxglove app connects: it
// retries until the server listens, subscribes to every advertised channel,
// validates each message against its channel's advertised schema (JSON by
// its JSON Schema; protobuf decoded from the base64 descriptor set the
// protocol advertises, as Foxglove's viewers decode it, every field of the
// type on the wire), and when the server closes prints one JSON summary
// line.
//
//   node live_client.mjs URL [CONNECT_TIMEOUT_S] [CHANNELS]
//
// Prints "subscribed N" once it has subscribed to CHANNELS channels (9 if
// not given; a test starts the run then). Exit 1 if it never connects.
import wsProtocol from "@foxglove/ws-protocol";
import { protobufFromBinaryDescriptor } from "@mcap/support";
import Ajv from "ajv";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, connectTimeout = "20", expectedChannels = "9"] = process.argv.slice(2);
if (!url) {
  console.error("usage: live_client.mjs URL [CONNECT_TIMEOUT_S]");
  process.exit(2);
}
const deadline = Date.now() + Number(connectTimeout) * 1000;
// The foxglove crate's server speaks foxglove.sdk.v1 besides the classic one.
const SUBPROTOCOLS = [FoxgloveClient.SUPPORTED_SUBPROTOCOL, "foxglove.sdk.v1"];
/** Channels the recorder writes; subscribing waits until all are advertised. */
const EXPECTED_CHANNELS = Number(expectedChannels);
/** The per-tick topic whose distinct sequence numbers the summary counts. */
const SEQ_TOPICS = ["/sync/error", "/slave/tick"];

/** A channel's message as a plain object, or null if it fails its schema. */
function decoderOf(channel) {
  if (channel.schemaEncoding === "protobuf") {
    const descriptor = Buffer.from(channel.schema, "base64");
    const type = protobufFromBinaryDescriptor(descriptor).lookupType(channel.schemaName);
    return (data) => {
      // The protocol hands a DataView; protobufjs reads bytes.
      const message = type.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
      const present = type.toObject(message);
      const missing = type.fieldsArray.filter((f) => !(f.name in present)).map((f) => f.name);
      if (missing.length > 0) throw new Error(`fields not on the wire: ${missing.join(", ")}`);
      return type.toObject(message, { defaults: true, longs: Number });
    };
  }
  const validate = ajv.compile(JSON.parse(channel.schema));
  return (data) => {
    const value = JSON.parse(new TextDecoder().decode(data));
    if (!validate(value)) throw new Error(JSON.stringify(validate.errors));
    return value;
  };
}

const ajv = new Ajv({ allErrors: true, strict: false });
const channels = new Map(); // channel id -> { topic, schemaName, ... }
const bySubscription = new Map(); // subscription id -> channel id
const received = {};
const invalid = {};
const seqs = {};
const backwards = {};
const errors = [];
let subscribed = false;

function connect() {
  const ws = new WebSocket(url, SUBPROTOCOLS);
  const client = new FoxgloveClient({ ws });
  let opened = false;
  client.on("open", () => {
    opened = true;
  });
  client.on("advertise", (list) => {
    for (const channel of list) {
      let decode = null;
      try {
        decode = decoderOf(channel);
      } catch (error) {
        errors.push(`${channel.topic}: schema does not compile: ${error.message}`);
      }
      channels.set(channel.id, { ...channel, decode, lastTime: -1n });
    }
    if (!subscribed && channels.size >= EXPECTED_CHANNELS) {
      subscribed = true;
      for (const id of channels.keys()) bySubscription.set(client.subscribe(id), id);
      console.log(`subscribed ${channels.size}`);
    }
  });
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    const channel = channels.get(bySubscription.get(subscriptionId));
    if (!channel) return;
    const topic = channel.topic;
    received[topic] = (received[topic] ?? 0) + 1;
    if (timestamp < channel.lastTime) backwards[topic] = (backwards[topic] ?? 0) + 1;
    channel.lastTime = timestamp;
    let value;
    try {
      if (!channel.decode) throw new Error("no schema to decode by");
      value = channel.decode(data);
    } catch (error) {
      invalid[topic] = (invalid[topic] ?? 0) + 1;
      if (errors.length < 5) errors.push(`${topic}: ${error.message}`);
      return;
    }
    if (SEQ_TOPICS.includes(topic)) (seqs[topic] ??= new Set()).add(value.seq);
  });
  client.on("error", () => {});
  client.on("close", () => {
    if (!opened) {
      if (Date.now() > deadline) {
        console.error(`live_client: no server at ${url}`);
        process.exit(1);
      }
      setTimeout(connect, 100);
      return;
    }
    const advertised = [...channels.values()].map(({ topic, schemaName, schemaEncoding, encoding }) => ({
      topic, schemaName, schemaEncoding, encoding,
    }));
    const distinctSeqs = Object.fromEntries(Object.entries(seqs).map(([t, s]) => [t, s.size]));
    console.log(JSON.stringify({ advertised, received, invalid, backwards, distinctSeqs, errors }));
    process.exit(0);
  });
}

connect();
