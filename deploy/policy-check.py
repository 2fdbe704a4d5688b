#!/usr/bin/env python3
"""The rules the deployment files must keep beyond schema validity (make k8s-validate runs this
after kubernetes-validate).

deploy/k8s: every pod runs as a numeric non-root user with the runtime's seccomp profile, every
container without privilege escalation, capabilities or a writable root filesystem (and with
volumes at /tmp and /dev/shm), every pod is selected by a NetworkPolicy, no Secret is committed
(the token is created by the user), and kustomization.yaml lists exactly the other manifests.
deploy/docker-compose.yml: SOAP_TOKEN has no fallback value (`${SOAP_TOKEN:?message}`), and
every service runs read-only with all capabilities dropped and no-new-privileges.

    python3 deploy/policy-check.py deploy
"""
import os
import re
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


def compose_problems(path):
    with open(path) as fh:
        compose = yaml.safe_load(fh)
    problems = []
    for name, svc in compose.get("services", {}).items():
        where = f"{os.path.basename(path)} service {name}"
        token = (svc.get("environment") or {}).get("SOAP_TOKEN")
        if token is None or not re.fullmatch(r"\$\{SOAP_TOKEN:\?[^}]+\}", str(token)):
            problems.append(f"{where}: SOAP_TOKEN is {token!r}, not required from the user (${{SOAP_TOKEN:?...}})")
        if svc.get("read_only") is not True:
            problems.append(f"{where}: read_only is not true")
        if svc.get("cap_drop") != ["ALL"] or svc.get("cap_add"):
            problems.append(f"{where}: cap_drop is not [ALL] (or cap_add is set)")
        if "no-new-privileges:true" not in (svc.get("security_opt") or []):
            problems.append(f"{where}: no no-new-privileges:true in security_opt")
        if "/tmp" not in (svc.get("tmpfs") or []):
            problems.append(f"{where}: no tmpfs at /tmp (the root filesystem is read-only)")
        if svc.get("privileged"):
            problems.append(f"{where}: privileged")
    return problems


def main(deploy_dir):
    directory = os.path.join(deploy_dir, "k8s")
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
    problems += compose_problems(os.path.join(deploy_dir, "docker-compose.yml"))
    for p in problems:
        print("deploy policy:", p, file=sys.stderr)
    print(f"deploy policy: {len(docs)} Kubernetes objects in {len(files)} files and the compose file, "
          f"{len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "deploy"))
