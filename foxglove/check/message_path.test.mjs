// node --test message_path.test.mjs: the message path parser and resolver.
import { test } from "node:test";
import assert from "node:assert/strict";
import { parseMessagePath, unresolved } from "./message_path.mjs";

const schemas = new Map([
  ["/master/state", {
    type: "object",
    properties: { x1: { type: "number" }, nested: { $ref: "#/definitions/N" }, list: { type: "array", items: { type: "object", properties: { r: { type: "number" } } } } },
    definitions: { N: { type: "object", properties: { deep: { type: "number" } } } },
  }],
]);

test("the documented forms parse and resolve", () => {
  for (const path of [
    "/master/state.x1",
    "/master/state.nested.deep",
    "/master/state.list[1].r",
    "/master/state.list[-1].r",
    "/master/state.list[:].r",
    "/master/state.list[$a:$b].r",
    "/master/state.list{r==1}.r",
    "/master/state.x1.@log10",
    '"/master/state"."x1"',
  ]) {
    const parsed = parseMessagePath(path);
    assert.ok(parsed, path);
    assert.equal(unresolved(parsed, schemas), undefined, path);
  }
});

test("a field name Foxglove cannot address does not parse", () => {
  for (const path of ["/master/state.x.1 [m]", "/master/state.", "/master/state.x1.@", "/master/state[", "", "/master/state.x1 "]) {
    assert.equal(parseMessagePath(path), undefined, path);
  }
});

test("a path to no field of the schema does not resolve", () => {
  assert.match(unresolved(parseMessagePath("/master/state.x.1"), schemas), /has no field "x"/);
  assert.match(unresolved(parseMessagePath("/master/state.x1[0]"), schemas), /not an array/);
  assert.match(unresolved(parseMessagePath("/elsewhere.x1"), schemas), /no topic/);
  // A quoted name with a dot is one field, which this schema lacks.
  assert.match(unresolved(parseMessagePath('/master/state."x.1 [m]"'), schemas), /no field "x.1 \[m\]"/);
});
