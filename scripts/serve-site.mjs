// Serves the static site (`npm run build` → web/dist) the way a plain static host would, under any path:
//   node scripts/serve-site.mjs [--base /some/path/] [--port 4173] [--dir web/dist]
// Nothing is rewritten: the page must find everything by relative URLs. The headers are the ones a host should
// send: Vite's hashed files (assets/) never change under their name, so a browser keeps them for a year; every
// other file (the page, the model, the character) is revalidated on each visit, so a new build shows at once
// and a second visit of an unchanged site downloads nothing but answers of 304.
import { createReadStream, existsSync, statSync } from 'node:fs';
import { createServer } from 'node:http';
import { extname, join, normalize, resolve, sep } from 'node:path';
import { fileURLToPath } from 'node:url';

const TYPES = {
  '.html': 'text/html; charset=utf-8', '.js': 'text/javascript; charset=utf-8', '.css': 'text/css; charset=utf-8',
  '.json': 'application/json; charset=utf-8', '.wasm': 'application/wasm', '.svg': 'image/svg+xml',
  '.glb': 'model/gltf-binary', '.onnx': 'application/octet-stream', '.png': 'image/png',
};
const IMMUTABLE = 'public, max-age=31536000, immutable';
const REVALIDATE = 'no-cache';

/** Starts serving `dir` at `base` (a path that starts and ends with "/"); resolves to the running server and its
 * URL. `port` 0 picks a free one. */
export function serveSite({ dir, base = '/', port = 0, host = '127.0.0.1' }) {
  if (!base.startsWith('/') || !base.endsWith('/')) throw new Error(`the base path must start and end with "/" (${base})`);
  const rootDir = resolve(dir);
  const server = createServer((req, res) => {
    const path = decodeURIComponent(new URL(req.url ?? '/', 'http://host').pathname);
    if (!path.startsWith(base)) return notFound(res);
    let file = normalize(join(rootDir, path.slice(base.length)));
    if (file !== rootDir && !file.startsWith(rootDir + sep)) return notFound(res);
    let stat;
    try {
      stat = statSync(file);
      if (stat.isDirectory()) { file = join(file, 'index.html'); stat = statSync(file); }
    } catch {
      return notFound(res);
    }
    const etag = `"${stat.size.toString(16)}-${Math.floor(stat.mtimeMs).toString(16)}"`;
    const hashed = path.slice(base.length).startsWith('assets/');
    res.setHeader('Content-Type', TYPES[extname(file)] ?? 'application/octet-stream');
    res.setHeader('Cache-Control', hashed ? IMMUTABLE : REVALIDATE);
    res.setHeader('ETag', etag);
    if (req.headers['if-none-match'] === etag) { res.statusCode = 304; return res.end(); }
    res.setHeader('Content-Length', stat.size);
    if (req.method === 'HEAD') return res.end();
    createReadStream(file).pipe(res);
  });
  return new Promise((done, fail) => {
    server.once('error', fail);
    server.listen(port, host, () => {
      const address = server.address();
      done({ server, url: `http://${host}:${address.port}${base}`, close: () => new Promise((r) => server.close(r)) });
    });
  });
}

function notFound(res) {
  res.statusCode = 404;
  res.setHeader('Content-Type', 'text/plain; charset=utf-8');
  res.end('not found');
}

if (process.argv[1] && resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  const args = process.argv.slice(2);
  const option = (name, fallback) => { const i = args.indexOf(`--${name}`); return i >= 0 ? args[i + 1] : fallback; };
  const root = join(fileURLToPath(new URL('.', import.meta.url)), '..');
  const dir = option('dir', join(root, 'web', 'dist'));
  if (!existsSync(join(dir, 'index.html'))) {
    console.error(`${dir} holds no built site: run \`npm run build\` first`);
    process.exit(1);
  }
  const { url } = await serveSite({
    dir,
    base: option('base', '/'),
    port: Number(option('port', process.env.PORT ?? 4173)),
  });
  console.log(`serving the static site at ${url}`);
}
