# The temporal ensemble's coefficient, tried on tuning seeds (200,000+: disjoint from the demonstrations'
# 0+ and the evaluation seeds 100,000+), for the vision base and its adapter alike.
set -x
CK=/work/runs/solo2/runs/DECO/checkpoints/step_0002000
AD=/work/runs/solo2/runs/DECO.p/adapter
O=/work/runs/ensemble/tune
E="--task plug_insert --episodes 24 --seed 200000 --batch 8 --image-size 96 128 --n-videos 0 --workers 2"
for c in -1.0 -0.3 -0.1; do
  deco eval --checkpoint $CK $E --temporal-ensemble-coeff $c --out $O/c$c/DECO
  deco eval --checkpoint $CK --adapter $AD $E --temporal-ensemble-coeff $c --out $O/c$c/DECO.p
done
