// Headless Chromium with WebGPU on SwiftShader, for the browser tests
// (chromium.mjs, serve.mjs): the system's Chromium (PATINA_CHROMIUM, default
// /usr/bin/chromium), started by playwright-core. Exits with status 3 when it
// cannot start, which the Rust tests read as "Chromium is missing".

import { chromium } from 'playwright-core';

export const executablePath = process.env.PATINA_CHROMIUM ?? '/usr/bin/chromium';

/** The flags that give headless Chromium a WebGPU adapter on SwiftShader, as root. */
export const webgpuArgs = ['--enable-unsafe-webgpu', '--use-webgpu-adapter=swiftshader', '--enable-features=Vulkan',
  '--use-vulkan=swiftshader', '--no-sandbox', '--disable-background-networking'];

/** Launches Chromium with `args`, or exits with status 3. */
export async function launch(args = webgpuArgs) {
  try {
    return await chromium.launch({ executablePath, args });
  } catch (e) {
    console.error(`cannot start Chromium (${executablePath}): ${e.message}`);
    process.exit(3);
  }
}
