// Bundles the study client (client/main.js + three.js) and the editor (editor/main.js +
// wavesurfer.js) into dist/, with their pages. No CDN, no
// network at run time: everything the browser loads comes from the study server.
import { build } from 'esbuild';
import { copyFileSync, mkdirSync, readFileSync, renameSync, rmSync, writeFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const tmp = join(here, 'dist.tmp');
rmSync(tmp, { recursive: true, force: true });
mkdirSync(tmp);
// The study client, the tests' bridge onto it, and the tagging editor (`lipsync edit`), each
// one bundle.
for (const [entry, out] of [['client/main.js', 'client.js'], ['client/bridge.js', 'bridge.js'],
  ['editor/main.js', 'editor.js']]) {
  await build({
    entryPoints: [join(here, entry)],
    bundle: true,
    format: 'esm',
    minify: true,
    sourcemap: true,
    target: ['chrome110', 'firefox115', 'safari16'],
    outfile: join(tmp, out),
    logLevel: 'warning',
  });
}
for (const f of ['client/index.html', 'client/client.css', 'editor/editor.html', 'editor/editor.css']) {
  copyFileSync(join(here, f), join(tmp, f.split('/')[1]));
}
// The tests' page: the participant's, with the bridge (`window.__study`) loaded before the client.
const page = readFileSync(join(here, 'client', 'index.html'), 'utf8');
const clientTag = '<script type="module" src="client.js"></script>';
if (!page.includes(clientTag)) throw new Error('client/index.html: no client.js script tag for the test page');
writeFileSync(join(tmp, 'test.html'), page.replace(clientTag, `<script type="module" src="bridge.js"></script>\n${clientTag}`));
// What went into the bundles, for `lipsync --version`.
const version = (pkg) => JSON.parse(readFileSync(join(here, '..', '..', 'node_modules', pkg, 'package.json'))).version;
writeFileSync(join(tmp, 'versions.json'),
  JSON.stringify({ three: version('three'), 'wavesurfer.js': version('wavesurfer.js') }, null, 1) + '\n');
// Swap in whole, so a server never serves half a build.
rmSync(join(here, 'dist'), { recursive: true, force: true });
renameSync(tmp, join(here, 'dist'));
