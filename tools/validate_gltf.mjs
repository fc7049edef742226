// Validates glTF 2.0 files (.glb or .gltf) with the Khronos glTF-Validator and prints each
// report; the exit code is 1 when any file has an error, 2 for bad usage.
//
//   npm install --prefix "$HOME/.cache/bevy_voca/node" gltf-validator@2.0.0-dev.3.10
//   node tools/validate_gltf.mjs FILE.glb [FILE ...]
//
// The validator is looked up in $VOCA_GLTF_VALIDATOR (a node_modules folder), else in
// $HOME/.cache/bevy_voca/node/node_modules.

import { readFile } from 'node:fs/promises';
import { createRequire } from 'node:module';
import { basename, join } from 'node:path';
import { homedir } from 'node:os';

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error('usage: node tools/validate_gltf.mjs FILE.glb [FILE ...]');
  process.exit(2);
}
const modules = process.env.VOCA_GLTF_VALIDATOR || join(homedir(), '.cache', 'bevy_voca', 'node', 'node_modules');
let validator;
try {
  validator = createRequire(join(modules, 'noop.js'))('gltf-validator');
} catch (e) {
  console.error(`gltf-validator not found in ${modules}: ${e.message}`);
  process.exit(2);
}

let failed = false;
for (const file of files) {
  const bytes = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(bytes, { uri: basename(file), maxIssues: 0, writeTimestamp: false });
  const { numErrors, numWarnings, numInfos, numHints, messages } = report.issues;
  console.log(`${file}: glTF-Validator ${report.validatorVersion}: ${numErrors} errors, ${numWarnings} warnings, ${numInfos} infos, ${numHints} hints`);
  const severity = ['error', 'warning', 'info', 'hint'];
  for (const m of messages) {
    console.log(`  ${severity[m.severity] ?? m.severity} ${m.code} at ${m.pointer ?? m.offset ?? ''}: ${m.message}`);
  }
  if (report.info) {
    const i = report.info;
    console.log(
      `  ${i.drawCallCount} draw calls, ${i.totalVertexCount} vertices, ${i.totalTriangleCount} triangles, ` +
        `${i.animationCount} animations, ${i.materialCount} materials, morph targets: ${i.hasMorphTargets}, skins: ${i.hasSkins}`,
    );
  }
  if (numErrors > 0) failed = true;
}
process.exit(failed ? 1 : 0);
