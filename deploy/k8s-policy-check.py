#!/usr/bin/env python3
"""The rules the deploy/k8s manifests must keep beyond schema validity (make k8s-validate runs
this after kubernetes-validate): every pod runs as a numeric non-root user with the runtime's
seccomp profile, every container without privilege escalation, capabilities or a writable root
filesystem, every pod is selected by a NetworkPolicy, no Secret is committed (the token is
created by the user), and kustomization.yaml lists exactly the other manifests.

    python3 deploy/k8s-policy-check.py deploy/k8s
"""
import os
import sys

import yaml

WORKLOADS = {"Deployment", "StatefulSet", "DaemonSet", "Job", "ReplicaSet"}


def pod_problems(where, pod):
    problems = []
    psc = pod.get("securityContext", {})
    if psc.get("runAsNonRoot") is not True:
        problems.append(f"{where}: pod securityContext.runAsNonRoot is not true")
    if not isinstance(psc.get("runAsUser"), int) or psc["runAsUser"] == 0:
        problems.append(f"{where}: pod securityContext.runAsUser is not a numeric non-root uid")
    if psc.get("seccompProfile", {}).get("type") != "RuntimeDefault":
        problems.append(f"{where}: pod seccompProfile is not RuntimeDefault")
    mounts_needed = {"/tmp", "/dev/shm"}
    for c in pod.get("initContainers", []) + pod.get("containers", []):
        csc = c.get("securityContext", {})
        name = f"{where} container {c.get('name')}"
        if csc.get("allowPrivilegeEscalation") is not False:
            problems.append(f"{name}: allowPrivilegeEscalation is not false")
        if csc.get("readOnlyRootFilesystem") is not True:
            problems.append(f"{name}: readOnlyRootFilesystem is not true")
        if csc.get("capabilities", {}).get("drop") != ["ALL"] or csc.get("capabilities", {}).get("add"):
            problems.append(f"{name}: capabilities do not drop ALL (or add some)")
        if csc.get("privileged"):
            problems.append(f"{name}: privileged")
        mounted = {m["mountPath"] for m in c.get("volumeMounts", [])}
        for path in sorted(mounts_needed - mounted):
            problems.append(f"{name}: no volume at {path} (the root filesystem is read-only)")
        if any(e.get("name") == "SOAP_TOKEN" and "value" in e for e in c.get("env", [])):
            problems.append(f"{name}: SOAP_TOKEN written in the manifest")
    return problems


def main(directory):
    files = sorted(f for f in os.listdir(directory) if f.endswith(".yaml"))
    docs, problems = [], []
    for f in files:
        with open(os.path.join(directory, f)) as fh:
            docs += [(f, d) for d in yaml.safe_load_all(fh) if d]
    policies = [d["spec"]["podSelector"].get("matchLabels", {}) for _, d in docs if d["kind"] == "NetworkPolicy"]
    for f, d in docs:
        where = f"{f} {d['kind']}/{d.get('metadata', {}).get('name', '')}"
        if d["kind"] == "Secret":
            problems.append(f"{where}: a Secret is committed (users create soap-token themselves)")
        if d["kind"] in WORKLOADS:
            template = d["spec"]["template"]
            problems += pod_problems(where, template["spec"])
            labels = template["metadata"].get("labels", {})
            if not any(all(labels.get(k) == v for k, v in sel.items()) for sel in policies):
                problems.append(f"{where}: no NetworkPolicy selects its pods")
        if d["kind"] == "Kustomization":
            listed = set(d.get("resources", []))
            others = set(files) - {f}
            if listed != others:
                problems.append(f"{where}: resources {sorted(listed)} are not the manifests {sorted(others)}")
    for p in problems:
        print("k8s policy:", p, file=sys.stderr)
    print(f"k8s policy: {len(docs)} objects in {len(files)} files, {len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "deploy/k8s"))
