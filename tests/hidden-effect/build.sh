#!/usr/bin/env bash
# Builds data/hidden-effect/: synthetic firings of the reference device and of variants of it
# (a cold day, one initiator, a heavier pack), most with a physical effect of the library
# switched on, some with none, one with two, and one with a disturbance the library does not
# have (a snag of the pack over part of the stroke). Each firing goes through `pdd synth` with
# the rig's sampling rate, noise, channel offsets and a trigger delay, and with the ordinary
# parameters (burn-rate coefficient, orifice discharge coefficient) a few percent off the device
# file, as a propellant lot and a machining tolerance leave them.
#
# The files carry neutral names and nothing that tells the effect: the header holds only the
# test conditions. The labels go to tests/hidden-effect/answers.json, which only the tests open;
# data/hidden-effect/firings.csv lists each firing with its device file (what a test engineer
# knows before the firing).
#
# Usage: tests/hidden-effect/build.sh [SEEDS]   (from the repository root; SEEDS defaults to 10)
# Needs target/release/pdd (make build). The result is deterministic: the same pdd writes the
# same files.
set -euo pipefail

PDD=${PDD:-target/release/pdd}
SEEDS=${1:-10}
OUT=data/hidden-effect
ANSWERS=tests/hidden-effect/answers.json
RATE=25000
VELOCITY_RATE=5000

[ -x "$PDD" ] || { echo "error: $PDD not found: run make build first" >&2; exit 2; }
rm -rf "$OUT.tmp" && mkdir -p "$OUT.tmp"

# The heavier-pack device: the reference with a 30 % heavier pack.
awk '/"name": "reference"/ { sub("\"reference\"", "\"heavy pack\"") }
     /"m_pack"/ { pack = 1 }
     pack && /"value"/ { sub(/[0-9.]+/, "3.25"); pack = 0 }
     { print }' data/reference.json > "$OUT.tmp/heavy-pack.json"
"$PDD" check "$OUT.tmp/heavy-pack.json" > /dev/null

# Cases: id | device | variant settings | hidden effects (pdd --set, space-separated) | label
# Variant "cold" is a -30 C day, "one" fires one initiator; both appear in the header as test
# conditions. The strengths were chosen from their signatures (docs/effects.md): "weak" just
# above the noise, "strong" clearly visible.
CASES=$(cat <<'TABLE'
1|reference||-|none
2|reference|environment.operation.T_op=243.15K environment.assembly.T_as=243.15K|-|none
3|heavy-pack.json||-|none
4|reference|environment.operation.T_op=243.15K environment.assembly.T_as=243.15K|effects.piston_breakaway.F_breakaway=3000N|piston_breakaway:weak
5|reference|environment.operation.T_op=243.15K environment.assembly.T_as=243.15K|effects.piston_breakaway.F_breakaway=8000N|piston_breakaway:strong
6|reference||effects.seal_blowby.A_leak=3e-6m2|seal_blowby:weak
7|reference||effects.seal_blowby.A_leak=1.5e-5m2|seal_blowby:strong
8|reference||effects.gg_heat_loss.hc_extra=2000W/m2K|gg_heat_loss:weak
9|reference||effects.gg_heat_loss.hc_extra=10000W/m2K|gg_heat_loss:strong
10|reference||effects.ignition_delay.t_ign=0.8ms|ignition_delay:weak
11|reference||effects.ignition_delay.t_ign=1.2ms|ignition_delay:strong
12|reference||effects.burst_disk_opening.t_open=0.1ms|burst_disk_opening:weak
13|reference||effects.burst_disk_opening.t_open=0.4ms|burst_disk_opening:strong
14|heavy-pack.json||effects.mount_compliance.f_mount=2500Hz effects.mount_compliance.zeta_mount=0.2|mount_compliance:weak
15|heavy-pack.json||effects.mount_compliance.f_mount=1200Hz effects.mount_compliance.zeta_mount=0.08|mount_compliance:strong
16|reference|environment.operation.T_op=243.15K environment.assembly.T_as=243.15K|effects.pack_stiffness.stiffness_factor=1.15|pack_stiffness:weak
17|reference|environment.operation.T_op=243.15K environment.assembly.T_as=243.15K|effects.pack_stiffness.stiffness_factor=1.4|pack_stiffness:strong
18|reference|gas_generator.initiators.n_init=1|effects.condensed_phase.x_condensed=0.01|condensed_phase:weak
19|reference|gas_generator.initiators.n_init=1|effects.condensed_phase.x_condensed=0.05|condensed_phase:strong
20|reference||effects.gg_heat_loss.hc_extra=5000W/m2K effects.mount_compliance.f_mount=2000Hz effects.mount_compliance.zeta_mount=0.1|gg_heat_loss+mount_compliance:strong
21|reference||effects.pack_snag.F_snag=3000N effects.pack_snag.x_start=0.12m effects.pack_snag.x_end=0.2m|out_of_library:pack_snag
TABLE
)

# A fixed shuffle of the case numbers into the neutral firing numbers.
ORDER=(0 14 3 19 8 1 11 21 6 16 10 4 18 2 13 7 20 9 15 5 17 12)

printf 'file,device\n' > "$OUT.tmp/firings.csv"
answers='{\n  "_": "The hidden effects of data/hidden-effect (built by tests/hidden-effect/build.sh). Only the tests read this file.",\n  "firings": {'
first=1
while IFS='|' read -r id device variant effects label; do
    [ -n "$id" ] || continue
    firing=$(printf 'firing-%02d' "${ORDER[$id]}")
    config=data/reference.json
    [ "$device" = reference ] || config="$OUT.tmp/$device"
    for seed in $(seq 1 "$SEEDS"); do
        # Per case and seed: the ordinary parameters' lot-to-lot offsets, the trigger delay
        # and the channel offsets, from a fixed formula (no two alike, all reproducible).
        read -r beta0 cd trig off_gg off_pl off_f < <(awk -v c="$id" -v s="$seed" 'BEGIN {
            printf "%.6g %.6g %.6g %.6g %.6g %.6g\n",
              0.0023 * (1 + 0.03 * sin(1.7 * c + 0.9 * s)), 0.8 * (1 - 0.025 * cos(2.3 * c + 1.3 * s)),
              (0.6 + 0.12 * ((7 * s + 3 * c) % 11)) * 1e-3,
              2e4 * sin(3.1 * s + c), 1e4 * cos(2.2 * s + c), 60 * sin(1.3 * s + 2 * c) }')
        sets=(--set "gas_generator.propellant.beta0=$beta0" --set "gas_generator.orifices.Cd=$cd")
        for v in $variant; do sets+=(--set "$v"); done
        if [ "$effects" != - ]; then for e in $effects; do sets+=(--set "$e"); done; fi
        file=$(printf '%s-s%02d.csv' "$firing" "$seed")
        "$PDD" synth "$config" -o "$OUT.tmp/$file" "${sets[@]}" --seed $((1000 * id + seed)) \
            --rate $RATE --velocity-rate $VELOCITY_RATE --digits 6 --pre-trigger 0.01 --trigger-offset "$trig" \
            --offset "p_gg_pa=$off_gg" --offset "p_pl_pa=$off_pl" --offset "force_n=$off_f" 2> /dev/null
        # The device named in the header's source line is the one the engineer would use.
        dev_file=data/reference.json
        [ "$device" = reference ] || dev_file="data/hidden-effect/$device"
        printf '%s,%s\n' "$file" "$dev_file" >> "$OUT.tmp/firings.csv"
        [ $first = 1 ] || answers+=','
        first=0
        answers+=$(printf '\n    "%s": {"label": "%s", "case": %d, "seed": %d, "beta0": %s, "Cd": %s, "trigger_offset_s": %s}' \
            "$file" "$label" "$id" "$seed" "$beta0" "$cd" "$trig")
    done
    echo "case $id ($label): $firing, $SEEDS seeds" >&2
done <<< "$CASES"
answers+='\n  }\n}\n'
printf "$answers" > "$ANSWERS"
rm -rf "$OUT" && mv "$OUT.tmp" "$OUT"
echo "wrote $OUT ($(ls "$OUT" | wc -l) files) and $ANSWERS" >&2
