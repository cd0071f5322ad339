// Reads a whole recording as the Foxglove app loads it into its viewers:
// @mcap/core's indexed reader over the file, every message decoded by its
// channel's schema (protobuf through @mcap/support's
// protobufFromBinaryDescriptor, then decode and toObject({ defaults: true });
// JSON parsed) and kept, since Foxglove's plots hold every message. Prints
// one JSON line: messages, per topic, and the seconds reading took.
//
//   node read_all.mjs FILE.mcap
import { McapIndexedReader } from "@mcap/core";
import { protobufFromBinaryDescriptor } from "@mcap/support";
import { decompress } from "fzstd";
import { openSync, readSync, fstatSync } from "node:fs";

const [file] = process.argv.slice(2);
if (!file) {
  console.error("usage: read_all.mjs FILE.mcap");
  process.exit(2);
}
const start = process.hrtime.bigint();
const fd = openSync(file, "r");
const readable = {
  size: async () => BigInt(fstatSync(fd).size),
  read: async (offset, size) => {
    const buffer = new Uint8Array(Number(size));
    readSync(fd, buffer, 0, Number(size), Number(offset));
    return buffer;
  },
};
const decompressHandlers = { zstd: (buffer) => decompress(buffer) };
const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });

const decoders = new Map();
for (const [id, channel] of reader.channelsById) {
  const schema = reader.schemasById.get(channel.schemaId);
  if (channel.messageEncoding === "protobuf") {
    const type = protobufFromBinaryDescriptor(schema.data).lookupType(schema.name);
    decoders.set(id, (data) => type.toObject(type.decode(data), { defaults: true }));
  } else {
    const text = new TextDecoder();
    decoders.set(id, (data) => JSON.parse(text.decode(data)));
  }
}
const kept = [];
const perTopic = {};
for await (const message of reader.readMessages()) {
  const topic = reader.channelsById.get(message.channelId).topic;
  kept.push(decoders.get(message.channelId)(message.data));
  perTopic[topic] = (perTopic[topic] ?? 0) + 1;
}
const seconds = Number(process.hrtime.bigint() - start) / 1e9;
console.log(JSON.stringify({ messages: kept.length, perTopic, seconds }));
