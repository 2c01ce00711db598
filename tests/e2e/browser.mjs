// What the browser drivers share: headless Debian Chromium with WebGL on SwiftShader, and the
// emulated headset (IWER) bundled as a script to add before the page's own.
import { build } from 'esbuild';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));

export const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
export const ARGS = ['--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist',
  '--autoplay-policy=no-user-gesture-required', '--no-sandbox'];

export function launchOptions(viewport, extraArgs = []) {
  return { executablePath: CHROMIUM, headless: true, viewport, args: [...ARGS, ...extraArgs] };
}

// tests/e2e/emulator.js as one classic script at `outfile`, for context.addInitScript.
export async function buildEmulator(outfile) {
  await build({ entryPoints: [join(here, 'emulator.js')], bundle: true, format: 'iife', outfile, logLevel: 'warning' });
  return outfile;
}
