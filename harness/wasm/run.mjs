// Runs the wasm32 harness under node: instantiates it, prints its log and exits with
// status 0 only if every golden trace matched.
// usage: node run.mjs path/to/hgr_harness_wasm.wasm
import { readFileSync } from "node:fs";

const bytes = readFileSync(process.argv[2]);
let memory = null;
const decoder = new TextDecoder();
const imports = {
  env: {
    hgr_log(ptr, len) {
      process.stdout.write(decoder.decode(new Uint8Array(memory.buffer, ptr, len)));
    },
  },
};
const { instance } = await WebAssembly.instantiate(bytes, imports);
memory = instance.exports.memory;
let failures;
try {
  failures = instance.exports.run();
} catch (e) {
  console.error(`wasm harness trapped: ${e}`);
  process.exit(1);
}
process.exit(failures === 0 ? 0 : 1);
