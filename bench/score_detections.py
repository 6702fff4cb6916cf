#!/usr/bin/env python3
"""PASCAL VOC average precision (IoU 0.5, all-point interpolation) of detections against truth.

Usage: score_detections.py TRUTH.json DETECTIONS.json [KINDS.json]
TRUTH.json and DETECTIONS.json in geolift-synth's recognition/ formats; with KINDS.json
(detections_truth.json) also the count and mean score of each kind of box. Boxes matching an
ignored truth box (IoU >= 0.5) count neither way, as PASCAL's difficult ones.
"""
import json
import sys


def iou(a, b):
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def average_precision(truth, detections):
    boxes = {im["image"]: im["boxes"] for im in truth["images"]}
    ignored = {im["image"]: im.get("ignored", []) for im in truth["images"]}
    positives = sum(len(b) for b in boxes.values())
    ranked = [(d["score"], im["image"], d["box"]) for im in detections["images"]
              for d in im["detections"]]
    ranked.sort(key=lambda r: -r[0])
    used = {name: [False] * len(b) for name, b in boxes.items()}
    tp = fp = 0
    precision, recall = [], []
    for _, image, box in ranked:
        best, match = 0.5, -1
        for j, t in enumerate(boxes.get(image, [])):
            o = iou(box, t)
            if o >= best:
                best, match = o, j
        if match >= 0 and not used[image][match]:
            used[image][match] = True
            tp += 1
        elif match < 0 and any(iou(box, t) >= 0.5 for t in ignored.get(image, [])):
            continue
        else:
            fp += 1
        precision.append(tp / (tp + fp))
        recall.append(tp / max(positives, 1))
    for k in range(len(precision) - 2, -1, -1):
        precision[k] = max(precision[k], precision[k + 1])
    ap, last = 0.0, 0.0
    for p, r in zip(precision, recall):
        ap += (r - last) * p
        last = r
    return ap, positives, len(ranked)


def main():
    truth = json.load(open(sys.argv[1]))
    detections = json.load(open(sys.argv[2]))
    ap, positives, count = average_precision(truth, detections)
    print(f"ap={ap:.4f} truth_boxes={positives} detections={count}")
    if len(sys.argv) > 3:
        kinds = json.load(open(sys.argv[3]))
        stats = {}
        for im_d, im_k in zip(detections["images"], kinds["images"]):
            for d, k in zip(im_d["detections"], im_k["detections"]):
                s = stats.setdefault(k["kind"], [])
                s.append(d["score"])
        for kind, scores in sorted(stats.items()):
            print(f"  {kind}: {len(scores)} boxes, mean score {sum(scores) / len(scores):.3f}")


if __name__ == "__main__":
    main()
