// What each part of the WebAssembly core costs: the module's sections, and its code by the crate (and, for our
// own crate, the module) that each function comes from, raw and gzipped. Reads the function names from the
// module's "name" section, so give it the module as cargo links it (before wasm-bindgen and wasm-opt strip it):
//   node scripts/wasm-size.mjs wasm/target/wasm32-unknown-unknown/wasm-release/comet.wasm [--depth N] [--json]
// --depth 2 splits each crate by its modules (naga::front, naga::back, …).
// The gzipped size of a part is its functions' bodies compressed together, apart from the rest: parts compress a
// little better inside the whole module, so the column adds up to a bit more than the module's own gzipped size.
import { readFileSync } from 'node:fs';
import { gzipSync } from 'node:zlib';

/** Our crate's modules, gathered into the parts the page is made of. */
const OUR_PARTS = {
  render: 'renderer', nn: 'model', model: 'model', onnx: 'model', features: 'model', engine: 'model',
  intention: 'model', finishing: 'model', ik: 'model', contact: 'model', feedback: 'feedback (RGF, GMM)',
  gmm: 'feedback (RGF, GMM)', style: 'feedback (RGF, GMM)', bvh: 'parsers and import', asf: 'parsers and import',
  retarget: 'parsers and import', import: 'parsers and import', ground: 'parsers and import',
  motion: 'parsers and import', limits: 'parsers and import', skeleton: 'parsers and import',
  web: 'bindings (web.rs)', gltf_motion: 'exports (BVH, GLB)', steering: 'model', rng: 'model',
};
/** Other crates, by what they serve. */
const CRATE_PARTS = {
  wgpu: 'renderer', wgpu_core: 'renderer', wgpu_hal: 'renderer', wgpu_types: 'renderer', naga: 'renderer',
  glow: 'renderer', gltf: 'renderer', gltf_json: 'renderer', web_sys: 'renderer', bytemuck: 'renderer',
  // What wgpu and naga bring along.
  codespan_reporting: 'renderer', indexmap: 'renderer', parking_lot: 'renderer', parking_lot_core: 'renderer',
  smallvec: 'renderer', arrayvec: 'renderer', half: 'renderer', bit_set: 'renderer', naga_types: 'renderer',
  wgpu_naga_bridge: 'renderer', raw_window_handle: 'renderer', slotmap: 'renderer', unicode_width: 'renderer',
  lock_api: 'renderer', bitflags: 'renderer', log: 'renderer', once_cell: 'renderer', foldhash: 'renderer',
  serde_json: 'JSON (serde)', serde: 'JSON (serde)', serde_core: 'JSON (serde)', glam: 'maths (glam)',
  wasm_bindgen: 'bindings (web.rs)', js_sys: 'bindings (web.rs)', wasm_bindgen_futures: 'bindings (web.rs)',
  core: 'Rust std', alloc: 'Rust std', std: 'Rust std', dlmalloc: 'Rust std', hashbrown: 'Rust std',
  compiler_builtins: 'Rust std', libm: 'Rust std', itoa: 'JSON (serde)', zmij: 'JSON (serde)',
};
const STD = new Set(['core', 'alloc', 'std']);

function leb(bytes, at) {
  let value = 0, shift = 0, b;
  do { b = bytes[at++]; value += (b & 0x7f) * 2 ** shift; shift += 7; } while (b & 0x80);
  return [value, at];
}

function sections(bytes) {
  const out = [];
  let at = 8;
  while (at < bytes.length) {
    const id = bytes[at];
    const [size, body] = leb(bytes, at + 1);
    let name = ['custom', 'type', 'import', 'function', 'table', 'memory', 'global', 'export', 'start', 'element', 'code', 'data', 'datacount'][id] ?? `id ${id}`;
    if (id === 0) {
      const [len, s] = leb(bytes, body);
      name = `custom "${Buffer.from(bytes.subarray(s, s + len)).toString('utf8')}"`;
    }
    out.push({ id, name, start: body, end: body + size, bytes: body + size - at });
    at = body + size;
  }
  return out;
}

function importedFunctions(bytes, section) {
  let [count, at] = leb(bytes, section.start);
  let functions = 0;
  for (let i = 0; i < count; i++) {
    let len;
    [len, at] = leb(bytes, at); at += len;
    [len, at] = leb(bytes, at); at += len;
    const kind = bytes[at++];
    if (kind === 0) { functions++; [, at] = leb(bytes, at); }
    else if (kind === 1) { at++; const [flags, a] = leb(bytes, at); at = a; [, at] = leb(bytes, at); if (flags & 1) [, at] = leb(bytes, at); }
    else if (kind === 2) { const [flags, a] = leb(bytes, at); at = a; [, at] = leb(bytes, at); if (flags & 1) [, at] = leb(bytes, at); }
    else if (kind === 3) { at += 2; }
    else if (kind === 4) { at++; [, at] = leb(bytes, at); }
  }
  return functions;
}

function functionNames(bytes, section) {
  const names = new Map();
  let [len, at] = leb(bytes, section.start);
  at += len;
  while (at < section.end) {
    const kind = bytes[at++];
    const [size, body] = leb(bytes, at);
    if (kind === 1) {
      let [count, p] = leb(bytes, body);
      for (let i = 0; i < count; i++) {
        let index, n;
        [index, p] = leb(bytes, p);
        [n, p] = leb(bytes, p);
        names.set(index, Buffer.from(bytes.subarray(p, p + n)).toString('utf8'));
        p += n;
      }
    }
    at = body + size;
  }
  return names;
}

const ESCAPES = { SP: '@', BP: '*', RF: '&', LT: '<', GT: '>', LP: '(', RP: ')', C: ',' };

/** A Rust symbol in the legacy mangling (`_ZN4wgpu4core…17h<hash>E`, what rustc writes by default) as a path
 * (`wgpu::core::…`); other names as they are. */
function demangle(symbol) {
  // The v0 mangling (`_RNvNtCs…_4core3ptr…`), which the standard library's prebuilt code uses: its identifiers,
  // crate first, are enough to say where the function comes from.
  if (symbol.startsWith('_R')) {
    const parts = [];
    for (let at = 2; at < symbol.length;) {
      const c = symbol[at];
      if (c === 'B' || c === 's') {
        // A back-reference or a disambiguator: a base-62 number up to "_", no name in it.
        const end = symbol.indexOf('_', at);
        at = end < 0 ? symbol.length : end + 1;
      } else if (c >= '0' && c <= '9') {
        const digits = symbol.slice(at).match(/^\d+/)[0];
        at += digits.length;
        if (symbol[at] === '_') at++;
        parts.push(symbol.slice(at, at + Number(digits)));
        at += Number(digits);
      } else {
        at++;
      }
    }
    return parts.length ? `${parts.join('::')}::` : symbol;
  }
  if (!symbol.startsWith('_ZN') || !symbol.endsWith('E')) return symbol;
  const parts = [];
  let at = 3;
  while (at < symbol.length - 1) {
    const digits = symbol.slice(at).match(/^\d+/);
    if (!digits) break;
    at += digits[0].length;
    parts.push(symbol.slice(at, at + Number(digits[0])));
    at += Number(digits[0]);
  }
  if (/^h[0-9a-f]{16}$/.test(parts.at(-1) ?? '')) parts.pop();
  return parts.map((p) => p
    .replace(/^_\$/, '$')
    .replace(/\$([A-Z]{1,2}|u[0-9a-f]{2})\$/g, (_, code) => ESCAPES[code] ?? String.fromCharCode(parseInt(code.slice(1), 16)))
    .replace(/\.\./g, '::')).join('::');
}

/** The part a function belongs to, from its (demangled) name: the first crate path in it that is not the
 * standard library's (`core::ptr::drop_in_place<wgpu_core::…>` is the renderer's); `detail` is that path's first
 * `depth` segments (our crate's: one more, its module). */
function partOf(mangledOrNot, depth) {
  // Demangled v0 names carry each crate's hash (`core[2b1f…]::fmt`).
  const name = mangledOrNot.replace(/\[[0-9a-f]+\]/g, '');
  const paths = [...name.matchAll(/([A-Za-z_][A-Za-z0-9_]*(?:::[A-Za-z_][A-Za-z0-9_]*)*)::/g)].map((m) => m[1].split('::'));
  const known = paths.find((p) => !STD.has(p[0]) && (p[0] in CRATE_PARTS || p[0] === 'comet'));
  const path = known ?? paths[0];
  if (!path) return { part: 'unnamed (glue, intrinsics)', detail: name.replace(/[0-9]+$/, '') || 'unnamed' };
  const detail = path.slice(0, path[0] === 'comet' ? depth + 1 : depth).join('::');
  if (path[0] === 'comet') return { part: OUR_PARTS[path[1]] ?? `core (${path[1]})`, detail };
  return { part: CRATE_PARTS[path[0]] ?? 'other crates', detail };
}

const args = process.argv.slice(2);
const file = args.find((a) => !a.startsWith('--') && !/^\d+$/.test(a));
const json = args.includes('--json');
const depthAt = args.indexOf('--depth');
const depth = depthAt >= 0 ? Number(args[depthAt + 1]) : 1;
if (!file) {
  console.error('usage: node scripts/wasm-size.mjs MODULE.wasm [--depth N] [--json]');
  process.exit(2);
}
const bytes = new Uint8Array(readFileSync(file));
const all = sections(bytes);
const imports = all.find((s) => s.id === 2);
const nameSection = all.find((s) => s.name === 'custom "name"');
const names = nameSection ? functionNames(bytes, nameSection) : new Map();
const firstLocal = imports ? importedFunctions(bytes, imports) : 0;
const code = all.find((s) => s.id === 10);
const parts = new Map();
const details = new Map();
if (code) {
  let [count, at] = leb(bytes, code.start);
  for (let i = 0; i < count; i++) {
    const [size, body] = leb(bytes, at);
    const { part, detail } = partOf(demangle(names.get(firstLocal + i) ?? ''), depth);
    const slice = bytes.subarray(body, body + size);
    for (const [map, key] of [[parts, part], [details, detail]]) {
      const entry = map.get(key) ?? { functions: 0, bytes: 0, chunks: [] };
      entry.functions++;
      entry.bytes += size;
      entry.chunks.push(slice);
      map.set(key, entry);
    }
    at = body + size;
  }
}
const gz = (chunks) => gzipSync(Buffer.concat(chunks), { level: 9 }).length;
const table = (map) => [...map].map(([name, e]) => ({ name, functions: e.functions, bytes: e.bytes, gzipBytes: gz(e.chunks) }))
  .sort((a, b) => b.bytes - a.bytes);
const report = {
  module: file,
  bytes: bytes.length,
  gzipBytes: gzipSync(bytes, { level: 9 }).length,
  sections: all.map((s) => ({ name: s.name, bytes: s.bytes })),
  codeByPart: table(parts),
  codeByCrate: table(details),
};
if (json) {
  console.log(JSON.stringify(report, null, 2));
} else {
  const kb = (n) => (n / 1024).toFixed(1).padStart(8);
  console.log(`${file}: ${kb(report.bytes)} KiB, gzipped ${kb(report.gzipBytes)} KiB`);
  console.log('\nsection                     KiB');
  for (const s of report.sections) console.log(`${s.name.padEnd(24)}${kb(s.bytes)}`);
  for (const [title, rows] of [['code by part', report.codeByPart], ['code by crate or module', report.codeByCrate]]) {
    console.log(`\n${title.padEnd(32)}functions      KiB  gzip KiB`);
    for (const r of rows) console.log(`${r.name.padEnd(32)}${String(r.functions).padStart(9)}${kb(r.bytes)}${kb(r.gzipBytes)}`);
  }
}
