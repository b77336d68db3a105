// What the project's node scripts share (tests/web, bench/*.mjs): their command-line options and
// the headless chromium they drive.
import path from 'node:path';
import { pathToFileURL } from 'node:url';

const root = path.resolve(path.dirname(new URL(import.meta.url).pathname), '../..');

// Command-line options of a script: `opt(name, def)` is the value after `name`, else `def`;
// `build` the first argument unless it is an option (default "build"), resolved.
export function parseArgs(argv = process.argv.slice(2)) {
  const opt = (name, def) => {
    const i = argv.indexOf(name);
    return i >= 0 && i + 1 < argv.length ? argv[i + 1] : def;
  };
  const build = path.resolve(argv[0] && !argv[0].startsWith('--') ? argv[0] : 'build');
  return { argv, opt, build };
}

// Debian's chromium, headless, with WebGL on SwiftShader (the only software GL it offers
// headless; `--use-angle=gl` gives none), driven by playwright-core from web/node_modules.
// FAPSTREAM_CHROMIUM names another binary.
export async function launchChromium() {
  const { chromium } = await import(
      pathToFileURL(path.join(root, 'web/node_modules/playwright-core/index.mjs')).href);
  return chromium.launch({
    executablePath: process.env.FAPSTREAM_CHROMIUM ?? '/usr/bin/chromium',
    headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
           '--disable-background-networking', '--disable-component-update', '--disable-sync',
           '--use-gl=angle', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
  });
}
