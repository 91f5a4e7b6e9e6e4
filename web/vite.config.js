import { resolve } from 'node:path';
import { defineConfig } from 'vite';

// Three pages: the cab display (/), the dashboard (/dashboard -> dashboard.html) and the
// fleet page (/fleet -> fleet.html).
export default defineConfig({
  root: import.meta.dirname,
  base: '/',
  build: {
    outDir: 'dist',
    emptyOutDir: true,
    chunkSizeWarningLimit: 1200,
    rollupOptions: {
      input: { index: resolve(import.meta.dirname, 'index.html'), dashboard: resolve(import.meta.dirname, 'dashboard.html'), fleet: resolve(import.meta.dirname, 'fleet.html') },
    },
  },
});
