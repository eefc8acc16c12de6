// Static file server for the repository root (the web app lives in /web/): correct MIME
// types (application/wasm, text/javascript for .js/.mjs), COOP/COEP so the page is
// cross-origin isolated (SharedArrayBuffer for a threaded core), and / -> /web/.
// Usage: PORT=8080 node tools/serve.mjs   (PORT=0 picks a free port; the URL is printed)
import http from 'node:http';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..');
const MIME = {
  '.html': 'text/html; charset=utf-8', '.js': 'text/javascript; charset=utf-8',
  '.mjs': 'text/javascript; charset=utf-8', '.css': 'text/css; charset=utf-8',
  '.json': 'application/json; charset=utf-8', '.wasm': 'application/wasm',
  '.map': 'application/json; charset=utf-8', '.stl': 'model/stl', '.png': 'image/png',
  '.svg': 'image/svg+xml', '.ico': 'image/x-icon', '.txt': 'text/plain; charset=utf-8',
  '.md': 'text/markdown; charset=utf-8', '.vtk': 'text/plain; charset=utf-8',
};
const ISOLATION = {
  'Cross-Origin-Opener-Policy': 'same-origin',
  'Cross-Origin-Embedder-Policy': 'require-corp',
  'Cross-Origin-Resource-Policy': 'same-origin',
};

/** Maps a URL path onto a file under ROOT, or null when it escapes ROOT. */
function resolvePath(urlPath) {
  let p;
  try { p = decodeURIComponent(urlPath.split('?')[0]); } catch { return null; }
  const full = path.resolve(ROOT, '.' + path.posix.normalize(p));
  return full === ROOT || full.startsWith(ROOT + path.sep) ? full : null;
}

function send(res, status, body, headers = {}) {
  res.writeHead(status, { ...ISOLATION, 'Content-Type': 'text/plain; charset=utf-8', ...headers });
  res.end(body);
}

function handle(req, res) {
  const url = new URL(req.url, 'http://localhost');
  if (url.pathname === '/' || url.pathname === '/web') {
    return send(res, 302, 'see /web/', { Location: '/web/' + url.search });
  }
  let file = resolvePath(url.pathname);
  if (!file) return send(res, 403, 'forbidden');
  fs.stat(file, (err, st) => {
    if (!err && st.isDirectory()) {
      if (!url.pathname.endsWith('/')) return send(res, 301, 'moved', { Location: url.pathname + '/' + url.search });
      file = path.join(file, 'index.html');
    }
    fs.stat(file, (err2, st2) => {
      if (err2 || !st2.isFile()) return send(res, 404, `not found: ${url.pathname}`);
      res.writeHead(200, {
        ...ISOLATION,
        'Content-Type': MIME[path.extname(file).toLowerCase()] || 'application/octet-stream',
        'Content-Length': st2.size,
        'Cache-Control': 'no-cache',
      });
      if (req.method === 'HEAD') return res.end();
      fs.createReadStream(file).pipe(res);
    });
  });
}

const port = Number(process.env.PORT ?? 8080);
const server = http.createServer(handle);
server.on('error', (e) => { console.error(`serve.mjs: ${e.message}`); process.exit(1); });
server.listen(port, () => {
  console.log(`hexmesh web app: http://localhost:${server.address().port}/`);
});
