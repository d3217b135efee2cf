"""Read RLDS folders with tensorflow-datasets + TensorFlow; prints steps and seconds as JSON.

Runs in the benchmark's own TensorFlow environment (``make bench-oxe`` creates it), never in
the project's: ``benchmarks/.tf-venv/bin/python benchmarks/tfds_reader.py DIR [DIR ...]``.
"""

import json
import sys
import time

import tensorflow_datasets as tfds

results = []
for directory in sys.argv[1:]:
    dataset = tfds.builder_from_directory(directory).as_dataset(split="train", shuffle_files=False)
    start, steps = time.perf_counter(), 0
    for episode in tfds.as_numpy(dataset):
        for _ in episode["steps"]:  # every feature of every step, images decoded
            steps += 1
    results.append({"directory": directory, "steps": steps, "seconds": time.perf_counter() - start})
print(json.dumps(results))
