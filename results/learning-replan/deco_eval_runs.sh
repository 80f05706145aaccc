set -x
CK=/work/runs/solo2/runs/DECO/checkpoints/step_0002000
AD=/work/runs/solo2/runs/DECO.p/adapter
O=/work/runs/replan
E="--task plug_insert --episodes 24 --seed 100000 --batch 8 --image-size 96 128 --n-videos 0 --workers 2"
deco eval --checkpoint $CK $E --n-action-steps 1 --out $O/n1-repro/DECO
deco eval --checkpoint $CK $E --n-action-steps 1 --noise-scale 0 --out $O/n1-noise0/DECO
deco eval --checkpoint $CK --adapter $AD $E --n-action-steps 1 --noise-scale 0 --out $O/n1-noise0/DECO.p
deco eval --checkpoint $CK $E --temporal-ensemble-coeff 0.01 --out $O/te/DECO
deco eval --checkpoint $CK --adapter $AD $E --temporal-ensemble-coeff 0.01 --out $O/te/DECO.p
