"""Reads a run dir's TensorBoard event files with TensorBoard's own reader and prints its scalars
as JSON: {tag: [[step, value], ...]} in the order the reader keeps them.

Usage: read_tfevents.py RUN_DIR
"""
import json
import sys

from tensorboard.backend.event_processing import event_accumulator


def main() -> None:
    acc = event_accumulator.EventAccumulator(sys.argv[1], size_guidance={event_accumulator.SCALARS: 0})
    acc.Reload()
    tags = acc.Tags()["scalars"]
    out = {tag: [[e.step, e.value] for e in acc.Scalars(tag)] for tag in tags}
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
