import { resolve } from 'node:path';
import { defineConfig } from 'vite';

// Two pages: the cab display (/) and the dashboard (/dashboard -> dashboard.html).
export default defineConfig({
  root: import.meta.dirname,
  base: '/',
  build: {
    outDir: 'dist',
    emptyOutDir: true,
    chunkSizeWarningLimit: 1200,
    rollupOptions: {
      input: { index: resolve(import.meta.dirname, 'index.html'), dashboard: resolve(import.meta.dirname, 'dashboard.html') },
    },
  },
});
