#!/usr/bin/env bash
# Builds every device file of the test campaign from data/reference.json with
# `pdd check --set ... --write`: the edits of each configuration are visible here, in one place,
# and the committed files are this script's output (tests/campaign.rs rebuilds them into a
# scratch folder and compares).
#
# Usage: data/campaign/build.sh [OUT_DIR]      (default: data/campaign)
#        PDD=path/to/pdd data/campaign/build.sh (default: target/release/pdd)
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="${1:-$here}"
pdd="${PDD:-$root/target/release/pdd}"
reference="$root/data/reference.json"
if [ ! -x "$pdd" ]; then
    echo "build.sh: $pdd not found; build it first (make build) or set PDD" >&2
    exit 2
fi
mkdir -p "$out"

# Conditioning temperatures. The thesis tests at ambient, hot and cold (4.2.1.3, 4.2.2.3-4)
# without giving the hot and cold values; its ambient is 21 C (Table 19). Written in K, the
# file's SI unit: 233.15 K reads as exactly the K of `# temperature_c: -40` in a measured file's
# header (workflows::conditions), where -40 degC would convert with a round-off.
temperature_c() {
    case "$1" in
        ambient) echo 21 ;;
        hot) echo 70 ;;
        cold) echo -40 ;;
    esac
}
temperature_k() {
    case "$1" in
        ambient) echo 294.15 ;;
        hot) echo 343.15 ;;
        cold) echo 233.15 ;;
    esac
}
temperature_source() {
    case "$1" in
        ambient) echo "thesis: ambient test at 21 C (Table 19 nominal); propellant and ambient conditioned to it" ;;
        hot) echo "chosen: hot conditioning at +70 C, a usual upper qualification temperature of pyrotechnic devices (the thesis' hot tests, 4.2.1.3 and 4.2.2.3, give no value); the gas generator sealed at 21 C (assembly.T_as) and conditioned at constant volume (thesis Table 14)" ;;
        cold) echo "chosen: cold conditioning at -40 C, a usual lower qualification temperature of pyrotechnic devices (the thesis' cold tests, 4.2.1.3 and 4.2.2.4, give no value); the gas generator sealed at 21 C (assembly.T_as) and conditioned at constant volume (thesis Table 14)" ;;
    esac
}
initiators_name() {
    if [ "$1" = 1 ]; then echo "1-initiator"; else echo "$1-initiators"; fi
}
initiators_words() {
    if [ "$1" = 1 ]; then echo "1 initiator"; else echo "$1 initiators"; fi
}
initiators_source() {
    if [ "$1" = 1 ]; then
        echo "chosen: a single-initiator firing, one of the reference's two initiators fitted (the model takes 1 or 2 initiators, docs/model.md 17.1)"
    else
        echo "thesis 4.1.1.1: 2 initiators"
    fi
}

# One device file: write NAME DESCRIPTION EDIT... (an edit is --set/--source with its argument).
write() {
    local name="$1" description="$2"
    shift 2
    "$pdd" check "$reference" "$@" --name "$name" --description "$description" --write "$out/$name.json" >/dev/null
}

# Closed bomb (thesis 3.5.1, 4.2.1): the gas generator fires into a fixed tank in place of the
# mortar. PDD1 is the small tank, PDD2 the much larger one (4.2.1.2); the thesis gives neither
# volume. The tanks are geometrically similar (a cylinder as long as it is wide), so the wall
# area scales as V^(2/3), as `pdd run --conditions-from` scales it (workflows::conditions).
tank_volume() { case "$1" in pdd1) echo 250 ;; pdd2) echo 2000 ;; esac; }
tank_area() { case "$1" in pdd1) echo 219.7 ;; pdd2) echo 878.8 ;; esac; }
tank_volume_source() {
    case "$1" in
        pdd1) echo "chosen: PDD1 small tank (thesis 4.2.1.2 gives no volume): 250 cm3, about 4 times the gas generator's 62.8 cm3 (V_cc + V_pcc), so the tank rises to some 16 MPa, below the 30 MPa burst-disk rating" ;;
        pdd2) echo "chosen: PDD2 much larger tank (thesis 4.2.1.2 gives no volume): 2000 cm3, 8 times PDD1 and about the reference mortar's plenum at stroke end (63.6 cm2 x 0.34 m = 2163 cm3), so the tank pressure is of the order of the deployment test's plenum pressure" ;;
    esac
}
tank_area_source() {
    case "$1" in
        pdd1) echo "chosen: wall area of a 250 cm3 cylinder as long as it is wide (D = L = 68.3 mm: 1.5 pi D^2 = 219.7 cm2)" ;;
        pdd2) echo "chosen: PDD1's wall area scaled as V^(2/3) for a geometrically similar tank (219.7 cm2 x 8^(2/3) = 878.8 cm2)" ;;
    esac
}

for temperature in ambient hot cold; do
    t_c="$(temperature_c "$temperature")"
    t_source="$(temperature_source "$temperature")"
    for n in 2 1; do
        n_name="$(initiators_name "$n")"
        n_source="$(initiators_source "$n")"
        n_words="$(initiators_words "$n")"
        conditions=(
            --set "environment.operation.T_op=$(temperature_k "$temperature")K" --source "environment.operation.T_op=$t_source"
            --set "gas_generator.initiators.n_init=$n" --source "gas_generator.initiators.n_init=$n_source"
        )
        for tank in pdd1 pdd2; do
            size="small"
            [ "$tank" = pdd2 ] && size="large"
            write "closed-bomb-$tank-$temperature-$n_name" \
                "Closed-bomb test (thesis 3.5.1, 4.2.1), ${tank^^} $size tank: the reference device's gas generator fired into a fixed $(tank_volume "$tank") cm3 tank, no piston; $temperature conditioning ($t_c C), $n_words. Built by data/campaign/build.sh from data/reference.json; every edited value says why in its source." \
                --set test.kind=closed_bomb --set test.ground=false \
                --set "test.closed_bomb.V_tank=$(tank_volume "$tank")cm3" \
                --source "test.closed_bomb.V_tank=$(tank_volume_source "$tank")" \
                --set "test.closed_bomb.A_tank=$(tank_area "$tank")cm2" \
                --source "test.closed_bomb.A_tank=$(tank_area_source "$tank")" \
                "${conditions[@]}"
        done
        write "deployment-$temperature-$n_name" \
            "Deployment test (thesis 4.2.2.1, 4.2.2.3-4): the reference device on a ground stand, firing its 2.5 kg pack vertically; $temperature conditioning ($t_c C), $n_words. Built by data/campaign/build.sh from data/reference.json; every edited value says why in its source." \
            "${conditions[@]}"
        write "ejection-$temperature-$n_name" \
            "Ejection test (thesis 4.2.2.2): the reference device on a ground stand with a higher ejected load, the pack ballasted to 4.0 kg; $temperature conditioning ($t_c C), $n_words. Built by data/campaign/build.sh from data/reference.json; every edited value says why in its source." \
            --set test.kind=ejection \
            --set mortar.pack.m_pack=4.0kg \
            --source "mortar.pack.m_pack=chosen: ejection test with a higher ejected load: the pack ballasted from 2.5 kg to 4.0 kg (pack and lid 4.12 kg against 2.62 kg), its length and compression law kept. The thesis heads its ejection test 'Propellant Load: higher' and gives no masses; here the propellant stays at the reference 8.01 g and the higher load is the ejected mass" \
            "${conditions[@]}"
    done
done

write flight-mars \
    "Flight at Mars conditions: the reference device, sealed on Earth (assembly at 101325 Pa and 21 C), fired at 6 mbar and -60 C in CO2 under Mars gravity, 30 deg from the vertical, no ground. Built by data/campaign/build.sh from data/reference.json; every edited value says why in its source." \
    --set test.kind=flight --set test.ground=false \
    --set environment.operation.P_op=6mbar \
    --source "environment.operation.P_op=chosen: Mars surface-level ambient pressure, about 6 mbar" \
    --set environment.operation.T_op=213.15K \
    --source "environment.operation.T_op=chosen: Mars ambient -60 C; the model's T_op is also the propellant's conditioning temperature (thesis Table 12), so the device is taken at ambient (no heater)" \
    --set environment.assembly.P_as=101325Pa \
    --source "environment.assembly.P_as=thesis Tables 13-14: the gas generator is sealed at assembly, on Earth at 1 atm; its initial pressure is P_as T_op/T_as" \
    --set environment.assembly.T_as=294.15K \
    --source "environment.assembly.T_as=thesis Tables 13-14: sealed on Earth at 21 C, then cooled at constant volume to T_op" \
    --set environment.air.M_air=44.01g/mol \
    --source "environment.air.M_air=CO2 atmosphere, 44.01 g/mol. The model has one ambient gas, which also fills the sealed gas generator (thesis Table 13 has a separate assembly gas): its 14 cm3 of free volume hold 25 mg of CO2 at the assembly density instead of 17 mg of air, against 8.01 g of propellant" \
    --set environment.air.gamma_air=1.29 \
    --source "environment.air.gamma_air=chosen: CO2 with cp/cv 1.29, its value near 300 K; ideal-gas CO2 is nearer 1.31 at 250 K (cp 0.791 kJ/kgK, R 0.1889 kJ/kgK) and higher still at -60 C. The ambient gas fills the plenum and the gas generator's sealed volume only, a few tens of mg beside 8 g of propellant gas" \
    --set environment.gravity.g=3.71 \
    --source "environment.gravity.g=Mars surface gravity 3.71 m/s2" \
    --set environment.gravity.flight_path_angle=30deg \
    --source "environment.gravity.flight_path_angle=chosen: 30 deg from the upward vertical, the mortar firing up and back into the wake of a capsule descending steeply under its heat shield; the angle enters only as the axial weight g cos(angle) = 3.21 m/s2, small beside the gas forces"
