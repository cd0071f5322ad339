// A third-party client of the Foxglove WebSocket protocol
// (@foxglove/ws-protocol over `ws`), as the Foxglove app connects: it
// retries until the server listens, subscribes to every advertised channel,
// validates each message against its channel's advertised JSON schema, and
// when the server closes prints one JSON summary line.
//
//   node live_client.mjs URL [CONNECT_TIMEOUT_S]
//
// Prints "subscribed N" once it has subscribed to N channels (a test starts
// the run then). Exit 1 if it never connects.
import wsProtocol from "@foxglove/ws-protocol";
import Ajv from "ajv";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, connectTimeout = "20"] = process.argv.slice(2);
if (!url) {
  console.error("usage: live_client.mjs URL [CONNECT_TIMEOUT_S]");
  process.exit(2);
}
const deadline = Date.now() + Number(connectTimeout) * 1000;
// The foxglove crate's server speaks foxglove.sdk.v1 besides the classic one.
const SUBPROTOCOLS = [FoxgloveClient.SUPPORTED_SUBPROTOCOL, "foxglove.sdk.v1"];
/** Channels the recorder writes; subscribing waits until all are advertised. */
const EXPECTED_CHANNELS = 9;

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
      let validate = null;
      try {
        validate = ajv.compile(JSON.parse(channel.schema));
      } catch (error) {
        errors.push(`${channel.topic}: schema does not compile: ${error.message}`);
      }
      channels.set(channel.id, { ...channel, validate, lastTime: -1n });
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
    const text = new TextDecoder().decode(data);
    let value;
    try {
      value = JSON.parse(text);
    } catch {
      invalid[topic] = (invalid[topic] ?? 0) + 1;
      return;
    }
    if (channel.validate && !channel.validate(value)) {
      invalid[topic] = (invalid[topic] ?? 0) + 1;
      if (errors.length < 5) errors.push(`${topic}: ${JSON.stringify(channel.validate.errors)}`);
    }
    if (topic === "/sync/error") (seqs[topic] ??= new Set()).add(value.seq);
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
