#!/bin/bash
# The image probes of docs/results/image-probe/README.md. Run from the repository root; it needs
# the build/ folders of the ablations it names (their READMEs give the commands).
set -e
O=docs/results/image-probe
p() { nice build/src/hograspflow probe-image --model "$1" --data "$2" --split "${4:-test}" --max-samples 400 --out "$O/$3" > /dev/null; echo "$3: $(python3 -c "import json;j=json.load(open('$O/$3/probe.json'));print(j['ta_with_image'], j['ta_image_alone'], j['ta_blank_image'], j['ta_other_image'], j['changed_blank'], round(j['descriptor_change'],4), round(j['image_alone_spread'],5))")"; }
p models/hograspflow-small build/ablate-wilor-sigma-4800/data bundled-wilor
p build/ablate-wilor-sigma-4800-3000/runs/flow-image-codebook/model build/ablate-wilor-sigma-4800-3000/data wilor-4800-3000
p build/ablate-2x-9600/runs/flow-image-codebook/model build/ablate-2x-9600/data 2x-9600-1500
p build/ablate-2x-9600-3000/runs/flow-image-codebook/model build/ablate-2x-9600-3000/data 2x-9600-3000
p build/ablate-2x-9600-3000-hd03/runs/flow-image-codebook/model build/ablate-2x-9600-3000/data 2x-9600-3000-hand-drop-0.3
p build/ablate-4x-9600-3000/runs/flow-image-codebook/model build/ablate-4x-9600-3000/data 4x-9600-3000
p build/ablate-4x-9600-3000-hd05/runs/flow-image-codebook/model build/ablate-4x-9600-3000/data 4x-9600-3000-hand-drop-0.5
p build/ablate-4x-9600-3000-cls1/runs/flow-image-codebook/model build/ablate-4x-9600-3000/data 4x-9600-3000-lambda-cls-1
# backbone.norm "group" (docs/results/ablation-4x-9600/README.md, "A normalised small CNN")
p build/ablate-4x-9600-3000-gn/runs/flow-image-codebook/model build/ablate-4x-9600-3000/data 4x-9600-3000-group-norm
# 6000 steps, GroupNorm CNN, hand_drop 0.5 (docs/results/ablation-4x-9600/README.md, "6000 steps")
p build/ablate-4x-9600-6000-image/runs/flow-image-codebook/model build/ablate-4x-9600-3000/data 4x-9600-6000-group-norm-hand-drop-0.5
# The same with photometric_augment 0.8 (docs/results/ablation-4x-9600/README.md, "Photometric
# augmentation"); probed on both splits
for s in test train; do
  p build/ablate-4x-9600-6000-photo/runs/flow-image-codebook/model build/ablate-4x-9600-3000/data 4x-9600-6000-photometric-$s $s
done
# The same without it on the 48-instances-per-family catalogue (docs/results/ablation-4x-9600/
# README.md, "More training objects"); probed on both splits
for s in test train; do
  p build/ablate-4x-9600-inst48-image/runs/flow-image-codebook/model build/inst48-4x/data 4x-9600-6000-instances-48-$s $s
done
# 96 instances per family: unseen objects probed on the 28800-sample set of that catalogue
# (synth --out build/inst96-4x-28800/data --samples 28800 --seed 7 --hand-noise 4x --instances 96),
# whose test split holds 597 samples; training objects on the training samples themselves
p build/ablate-4x-9600-inst96-image/runs/flow-image-codebook/model build/inst96-4x-28800/data 4x-9600-6000-instances-96-test test
p build/ablate-4x-9600-inst96-image/runs/flow-image-codebook/model build/inst96-4x/data 4x-9600-6000-instances-96-train train
# The same catalogue with 19200 samples and 12000 steps, each object seen as often as the 360
# objects above (docs/results/ablation-4x-9600/README.md, "744 objects seen as often as 360 were";
# synth --out build/inst96-4x-19200/data --samples 19200 --seed 7 --hand-noise 4x --instances 96)
p build/ablate-4x-19200-inst96-image-12000/runs/flow-image-codebook/model build/inst96-4x-28800/data 4x-19200-12000-instances-96-test test
p build/ablate-4x-19200-inst96-image-12000/runs/flow-image-codebook/model build/inst96-4x-19200/data 4x-19200-12000-instances-96-train train
# How fast the image alone learns the grasp type (README.md here, "The image alone"): runs of
# image-alone/*.json, trained with `train --config image-alone/NAME.json --data
# build/ablate-4x-9600-3000/data --out build/image-alone/NAME`; probed on both splits.
for n in hand-drop-0.9-none hand-drop-0.9-group hand-drop-0.99-group-6000 hand-drop-0.99-group-6000-photometric; do
  for s in train test; do
    nice build/src/hograspflow probe-image --model build/image-alone/$n/model --data build/ablate-4x-9600-3000/data --split $s --max-samples 400 --out $O/image-alone/$n-$s > /dev/null
    echo "image-alone/$n-$s: $(python3 -c "import json;j=json.load(open('$O/image-alone/$n-$s/probe.json'));print(j['ta_with_image'], j['ta_image_alone'], j['ta_blank_image'], j['ta_other_image'], j['changed_blank'])")"
  done
done
# The same run on the 48-instances-per-family catalogue (README.md here, "The image alone":
# synth --out build/inst48-4x/data --samples 9600 --seed 7 --hand-noise 4x --instances 48)
n=hand-drop-0.99-group-6000-instances-48
for s in train test; do
  nice build/src/hograspflow probe-image --model build/image-alone/$n/model --data build/inst48-4x/data --split $s --max-samples 400 --out $O/image-alone/$n-$s > /dev/null
  echo "image-alone/$n-$s: $(python3 -c "import json;j=json.load(open('$O/image-alone/$n-$s/probe.json'));print(j['ta_with_image'], j['ta_image_alone'], j['ta_blank_image'], j['ta_other_image'], j['changed_blank'])")"
done
