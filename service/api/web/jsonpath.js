// Where a field path such as `objects[3].radius` sits in a JSON text: the submit page selects it
// when an error that names it is clicked. A small scanner, not a full parser: the text already
// parsed (JSON.parse) before anything was sent, so it is valid JSON.

/** Split `objects[3].radius` into ["objects", 3, "radius"]. */
export function splitPath(path) {
  const out = [];
  for (const m of path.matchAll(/([^.[\]]+)|\[(\d+)\]/g)) out.push(m[2] !== undefined ? Number(m[2]) : m[1]);
  return out;
}

/**
 * [start, end) of the deepest part of `path` found in `text`: the key and value of the member
 * when the path ends at an object member, else the value. Null when not even the first part is.
 */
export function locate(text, path) {
  const want = splitPath(path);
  let i = 0, best = null;
  const ws = () => { while (i < text.length && " \t\r\n".includes(text[i])) i++; };
  const string = () => {                     // at a quote; returns the decoded string
    const start = i++;
    while (i < text.length && text[i] !== '"') i += text[i] === "\\" ? 2 : 1;
    i++;
    return JSON.parse(text.slice(start, i));
  };
  // Scan one value at path `at` (a prefix of `want` so far, or null once off the path).
  const value = (at, memberStart) => {
    ws();
    const start = memberStart ?? i;
    const c = text[i];
    if (c === "{" || c === "[") {
      i++;
      let index = 0;
      for (;;) {
        ws();
        if (text[i] === "}" || text[i] === "]") { i++; break; }
        if (text[i] === ",") { i++; continue; }
        let key = index++, keyStart = null;
        if (c === "{") { keyStart = i; key = string(); ws(); i++; /* the colon */ }
        const next = at !== null && at.length < want.length && want[at.length] === key ? [...at, key] : null;
        value(next, keyStart);
      }
    } else if (c === '"') string();
    else while (i < text.length && !",}] \t\r\n".includes(text[i])) i++;
    if (at !== null && at.length > 0 && (best === null || at.length > best.depth)) {
      best = { depth: at.length, start, end: i };
    }
  };
  try { value([]); } catch { return null; }
  return best ? [best.start, best.end] : null;
}
