#!/bin/bash
# The image probes of docs/results/image-probe/README.md. Run from the repository root; it needs
# the build/ folders of the ablations it names (their READMEs give the commands).
set -e
O=docs/results/image-probe
p() { nice build/src/hograspflow probe-image --model "$1" --data "$2" --split test --max-samples 400 --out "$O/$3" > /dev/null; echo "$3: $(python3 -c "import json;j=json.load(open('$O/$3/probe.json'));print(j['ta_with_image'], j['ta_image_alone'], j['ta_blank_image'], j['ta_other_image'], j['changed_blank'], round(j['descriptor_change'],4), round(j['image_alone_spread'],5))")"; }
p models/hograspflow-small build/ablate-wilor-sigma-4800/data bundled-wilor
p build/ablate-wilor-sigma-4800-3000/runs/flow-image-codebook/model build/ablate-wilor-sigma-4800-3000/data wilor-4800-3000
p build/ablate-2x-9600/runs/flow-image-codebook/model build/ablate-2x-9600/data 2x-9600-1500
p build/ablate-2x-9600-3000/runs/flow-image-codebook/model build/ablate-2x-9600-3000/data 2x-9600-3000
p build/ablate-2x-9600-3000-hd03/runs/flow-image-codebook/model build/ablate-2x-9600-3000/data 2x-9600-3000-hand-drop-0.3
p build/ablate-4x-9600-3000/runs/flow-image-codebook/model build/ablate-4x-9600-3000/data 4x-9600-3000
p build/ablate-4x-9600-3000-hd05/runs/flow-image-codebook/model build/ablate-4x-9600-3000/data 4x-9600-3000-hand-drop-0.5
p build/ablate-4x-9600-3000-cls1/runs/flow-image-codebook/model build/ablate-4x-9600-3000/data 4x-9600-3000-lambda-cls-1
