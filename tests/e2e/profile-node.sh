#!/usr/bin/env bash
# Where the wasm core's retrain spends its time, per function and per instruction, in Node
# (not part of `cargo xtask test`; needs `perf`: apt-get install -y linux-perf):
#   tests/e2e/profile-node.sh [PKG] [SEED] [FUNCTION]
# PKG: a wasm-bindgen `--target web` folder (default web/pkg); SEED: the retrain's seed
# (default 1). Runs twelve fresh retrains (RETRAINS=n in the environment for more: the share of the baseline compiler falls) at the paper's settings under `perf record`, with V8
# writing a jitdump of its machine code for each wasm function (`--perf-prof`), and prints the
# (M=…, N=…, EPS=…, KMEANS=… and SCENARIO=… in the environment change the settings, as in
# bench-ab.mjs)
# functions' shares. With FUNCTION (a part of a function's name, say coarse::search_wasm) it
# also prints that function's hottest instructions (`perf annotate` on V8's code; a stall
# shows on the instruction after the one that waits).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
pkg="${1:-$here/../../web/pkg}"
[[ -d "$pkg" ]] || { echo "profile-node.sh: no folder $pkg (PKG: a wasm-bindgen --target web folder, default web/pkg)" >&2; exit 2; }
pkg="$(cd "$pkg" && pwd)"
seed="${2:-1}"
func="${3:-}"
command -v perf > /dev/null || { echo "profile-node.sh: perf is missing (apt-get install -y linux-perf)" >&2; exit 2; }
[[ -f "$pkg/cck_lab.js" && -f "$pkg/cck_lab_bg.wasm" ]] || { echo "profile-node.sh: $pkg holds no cck_lab.js and cck_lab_bg.wasm (run cargo xtask build-web)" >&2; exit 2; }
[[ "$seed" =~ ^[0-9]+$ ]] || { echo "profile-node.sh: SEED must be a non-negative integer (got $seed)" >&2; exit 2; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cat > "$work/retrain.mjs" << 'EOF'
import { readFileSync } from 'node:fs';
const [dir, seed] = [process.argv[2], Number(process.argv[3])];
const m = await import(`file://${dir}/cck_lab.js`);
m.initSync({ module: readFileSync(`${dir}/cck_lab_bg.wasm`) });
const env = process.env;
const config = { scenario: env.SCENARIO ?? 'walls-spring', tau: 2, observables: Number(env.M ?? 9), dilation: Number(env.EPS ?? 1.1), samples: Number(env.N ?? 50000), seed, method: 'cck', ...(env.KMEANS ? { kmeans_sample: Number(env.KMEANS) } : {}) };
for (let r = 0; r < Number(process.env.RETRAINS ?? 12); r++) {
  const out = JSON.parse(m.handle_request(JSON.stringify({ type: 'train', id: r, fresh: true, config }), () => performance.now(), () => {}));
  // A DARE that finds no gain (M = 50 often) still ran every stage of the retrain.
  if (out.type !== 'trained' && out.stage !== 'lqr') throw new Error(out.message ?? 'no model');
}
EOF
cd "$work"
perf record -q -e cpu-clock -k mono -o perf.data node --perf-prof --perf-prof-annotate-wasm retrain.mjs "$pkg" "$seed" > /dev/null 2>&1
perf inject --jit -i perf.data -o jit.data > /dev/null 2>&1
perf report -i jit.data --stdio --sort sym 2> /dev/null > report.txt
grep -E "^ +[0-9]" report.txt | sed -n 1,${TOP:-20}p | sed -E 's/-(turbofan|liftoff)$/ (\1)/'
if [[ -n "$func" ]]; then
  sym="$(grep -m1 -o "JS:[^ ]*${func}[^ ]*turbofan" report.txt || true)"
  [[ -n "$sym" ]] || { echo "profile-node.sh: no optimised function matches $func" >&2; exit 1; }
  echo "hottest instructions of $sym (percent of its samples):"
  perf annotate -i jit.data --stdio -s "$sym" 2> /dev/null > annotate.txt || true
  grep -E '^ +[0-9.]+ :' annotate.txt | sort -rn | sed -n 1,25p
  # ANNOTATE_OUT=file keeps the whole annotated listing.
  if [[ -n "${ANNOTATE_OUT:-}" ]]; then cp annotate.txt "$ANNOTATE_OUT"; fi
fi
