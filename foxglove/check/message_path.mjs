// Foxglove's message path syntax, as its documentation gives it, and the
// check that a path names a field of its topic's JSON schema: a layout's
// Plot path that does not parse or resolve draws nothing in Foxglove.
//
// Tested by message_path.test.mjs (node --test), run from tests/foxglove.rs.

/**
 * A message path as Foxglove's documentation gives its syntax
 * (docs.foxglove.dev/docs/visualization/message-path-syntax): a topic
 * (letters, digits, `_`, `/`, `-`, or quoted), then `.field` (letters,
 * digits, `_`, `-`, or quoted), `[index]`, `[start:end]` (numbers or
 * `$variables`), `{field==value}` filters, and a final `.@modifier`.
 * Returns { topic, parts } or undefined when the text is not a path.
 */
export function parseMessagePath(text) {
  let at = 0;
  const word = (allowed) => {
    const start = at;
    while (at < text.length && allowed.test(text[at])) at += 1;
    return text.slice(start, at);
  };
  const quotedOr = (allowed) => {
    if (text[at] !== '"') return word(allowed) || undefined;
    let out = "";
    for (at += 1; at < text.length && text[at] !== '"'; at += 1) {
      if (text[at] === "\\") at += 1;
      out += text[at] ?? "";
    }
    if (text[at] !== '"') return undefined;
    at += 1;
    return out;
  };
  const topic = quotedOr(/[a-zA-Z0-9_/-]/);
  if (topic === undefined) return undefined;
  const parts = [];
  const bound = String.raw`\s*(-?\d+|\$[a-zA-Z0-9_]+)?\s*`;
  const slice = new RegExp(`^${bound}(:${bound})?$`);
  const filter = /^\s*[a-zA-Z0-9_.-]+\s*(==|!=|>=|<=|>|<)\s*\S.*$/;
  while (at < text.length) {
    const c = text[at];
    if (c === "." && text[at + 1] === "@") {
      at += 2;
      const modifier = word(/[a-zA-Z0-9_]/);
      if (!modifier || at !== text.length) return undefined;
      parts.push({ type: "modifier", name: modifier });
    } else if (c === ".") {
      at += 1;
      const name = quotedOr(/[a-zA-Z0-9_-]/);
      if (name === undefined) return undefined;
      parts.push({ type: "name", name });
    } else if (c === "[" || c === "{") {
      const close = text.indexOf(c === "[" ? "]" : "}", at);
      if (close < 0) return undefined;
      const inner = text.slice(at + 1, close);
      const ok = c === "[" ? inner.trim() !== "" && slice.test(inner) : filter.test(inner);
      if (!ok) return undefined;
      parts.push({ type: c === "[" ? "slice" : "filter" });
      at = close + 1;
    } else {
      return undefined;
    }
  }
  return { topic, parts };
}

/** The schema node a `$ref` (or a lone `allOf` of one) stands for. */
function deref(node, root) {
  for (let depth = 0; node && depth < 16; depth += 1) {
    if (node.$ref?.startsWith("#/")) {
      node = node.$ref.slice(2).split("/").reduce((n, key) => n?.[key], root);
    } else if (Array.isArray(node.allOf) && node.allOf.length === 1 && !node.properties) {
      node = node.allOf[0];
    } else {
      return node;
    }
  }
  return node;
}

/** Why `path` does not resolve to a field of its topic's schema, or undefined. */
export function unresolved(path, schemasByTopic) {
  const root = schemasByTopic.get(path.topic);
  if (!root) return `no topic ${path.topic} in the recording`;
  let node = deref(root, root);
  let named = path.topic;
  for (const part of path.parts) {
    if (part.type === "name") {
      const next = deref(node?.properties?.[part.name], root);
      if (!next) return `${named} has no field ${JSON.stringify(part.name)}`;
      node = next;
      named += `.${part.name}`;
    } else if (part.type === "slice") {
      if (!node?.items) return `${named} is not an array, yet it is indexed`;
      node = deref(node.items, root);
    } else if (part.type === "filter" && node?.items) {
      // A filter on an array keeps the elements that match.
      node = deref(node.items, root);
    }
  }
  return undefined;
}
