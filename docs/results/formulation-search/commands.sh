set -e
# Run from the repository root: bash docs/results/formulation-search/commands.sh
PY=${PY:-python}
DB=${DB:-/tmp/hc/search.db}
mkdir -p "$(dirname "$DB")"
G="--delta -3:3:25 --x0-samples 4 --seed 0 --jobs 2 --no-progress"
date
$PY -m codesign.cli sweep example1-case1 --store $DB $G --controllers robust --vary robust.mu0_rule=fixed,deadbeat-clipped --vary robust.G=lmi,zero
date
$PY -m codesign.cli sweep example1-case1 --store $DB $G --controllers imsmc --vary imsmc.formulation=paper,no-mapping,fixed-g --vary imsmc.init=zero
date
$PY -m codesign.cli sweep example1-case1 --store $DB $G --controllers imsmc --vary imsmc.formulation=paper,paper-mu-bounds,bounded-g,regularized,nominal-xi,certified,input-limited,no-mapping,fixed-g,contractive --vary imsmc.init=warm --vary imsmc.solver=gauss-newton
date
$PY -m codesign.cli sweep example1-case1 --store $DB --delta -3:3:7 --x0-samples 2 --seed 0 --jobs 2 --no-progress --controllers imsmc --vary imsmc.formulation=regularized,contractive --vary imsmc.init=warm --vary imsmc.solver=lm,ipopt,sqpmethod
date
$PY -m codesign.cli sweep example1-case1 --store $DB $G --controllers imsmc --vary imsmc.formulation=contractive,regularized --vary imsmc.init=warm --vary imsmc.solver=ipopt
date
$PY -m codesign.cli sweep-report $DB --by method --out docs/results/formulation-search
