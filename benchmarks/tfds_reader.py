"""Read RLDS folders with tensorflow-datasets + TensorFlow; prints steps and seconds (after episode 1) as JSON.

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
    start, steps, total = None, 0, 0
    for episode in tfds.as_numpy(dataset):
        count = sum(1 for _ in episode["steps"])  # every feature of every step, images decoded
        total += count
        if start is None:  # steady state: the first episode pays tf.data's graph set-up
            start = time.perf_counter()
        else:
            steps += count
    results.append(
        {"directory": directory, "steps": total, "timed_steps": steps, "seconds": time.perf_counter() - start}
    )
print(json.dumps(results))
