import { defineConfig } from 'vite';

export default defineConfig({
  root: '.',
  server: { host: '127.0.0.1', port: 5173, strictPort: true },
  build: { outDir: 'dist', target: 'es2022' },
  // The style worker (src/style-worker.ts) imports the core as an ES module.
  worker: { format: 'es' },
});
