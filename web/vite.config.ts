import { defineConfig } from 'vite';

export default defineConfig({
  root: '.',
  // Every URL of the build is relative to the page (scripts, styles, both WASM modules, the model files, the
  // character), so `dist/` works unchanged under any path of any static host.
  base: './',
  server: { host: '127.0.0.1', port: 5173, strictPort: true },
  preview: { host: '127.0.0.1', port: 4173, strictPort: true },
  // The WASM modules are assets fetched by URL (each build's glue asks for its own), never inlined as base64.
  build: { outDir: 'dist', target: 'es2022', assetsInlineLimit: 0, emptyOutDir: true },
  // The style worker (src/style-worker.ts) imports the core as an ES module.
  worker: { format: 'es' },
});
