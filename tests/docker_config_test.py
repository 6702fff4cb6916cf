#!/usr/bin/env python3
"""docker/Dockerfile and docker/compose.yaml hold what issue 13 asks of them (Docker itself is not
needed, nor run): base images pinned to an exact tag or a digest, no password in the compose file
(nor anywhere it would be read as one), GEOLIFT_HOME on a volume, and a database that listens on no
network port. Usage: docker_config_test.py REPOSITORY_ROOT"""
import re
import subprocess
import sys
import unittest
from pathlib import Path

import yaml

ROOT = Path(sys.argv.pop(1) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1])
GEOLIFT_HOME = "/home/geolift/.geolift"
# debian:12.8-slim, postgis/postgis:15-3.4.2, anything@sha256:<64 hex>.
PINNED = re.compile(r"^[\w./-]+(:[\w.-]*\d+\.\d+[\w.-]*)?(@sha256:[0-9a-f]{64})?$")


def pinned(image):
    return "@sha256:" in image or (PINNED.match(image) is not None and ":" in image)


class Dockerfile(unittest.TestCase):
    def setUp(self):
        self.text = (ROOT / "docker" / "Dockerfile").read_text()

    def test_base_images_are_pinned(self):
        stages = set()
        for line in self.text.splitlines():
            m = re.match(r"^FROM\s+(\S+)(?:\s+AS\s+(\S+))?", line, re.I)
            if not m:
                continue
            image, stage = m.group(1), m.group(2)
            if image not in stages:  # FROM an earlier stage needs no pin
                self.assertTrue(pinned(image), f"FROM {image}: not an exact tag or a digest")
            if stage:
                stages.add(stage)
        self.assertTrue(stages, "no FROM line")

    def test_geolift_home_is_a_volume(self):
        m = re.search(r"^ENV\s+GEOLIFT_HOME[= ](\S+)", self.text, re.M)
        self.assertIsNotNone(m, "no ENV GEOLIFT_HOME")
        self.assertEqual(m.group(1), GEOLIFT_HOME)
        volumes = re.findall(r"^VOLUME\s+(.+)$", self.text, re.M)
        self.assertTrue(any(GEOLIFT_HOME in v for v in volumes), f"no VOLUME for {GEOLIFT_HOME}")


class Compose(unittest.TestCase):
    def setUp(self):
        self.text = (ROOT / "docker" / "compose.yaml").read_text()
        self.doc = yaml.safe_load(self.text)

    def environment(self, service):
        env = service.get("environment") or {}
        if isinstance(env, list):
            env = dict(item.split("=", 1) if "=" in item else (item, "") for item in env)
        return env

    def test_no_password_in_the_file(self):
        for name, service in self.doc["services"].items():
            for key, value in self.environment(service).items():
                self.assertNotRegex(key, r"(?i)PASSWORD(?!_FILE)", f"{name}: {key}")
                # postgresql://user:secret@host
                self.assertNotRegex(str(value), r"://[^/@:]*:[^/@]*@", f"{name}: {key}={value}")
                self.assertNotRegex(str(value), r"(?i)password=", f"{name}: {key}={value}")

    def test_images_are_pinned_or_built_here(self):
        for name, service in self.doc["services"].items():
            if "build" in service:
                self.assertEqual(service["build"]["dockerfile"], "docker/Dockerfile")
                continue
            image = service.get("image", "")
            built = any("build" in s and s.get("image") == image
                        for s in self.doc["services"].values())
            self.assertTrue(built or pinned(image), f"{name}: image {image!r} is not pinned")

    def test_geolift_home_is_on_a_named_volume(self):
        mounts = self.doc["services"]["geolift"].get("volumes", [])
        sources = [m.split(":")[0] for m in mounts if m.split(":")[1] == GEOLIFT_HOME]
        self.assertEqual(len(sources), 1, f"no volume at {GEOLIFT_HOME}: {mounts}")
        self.assertIn(sources[0], self.doc.get("volumes") or {})

    def test_the_database_has_no_network_port(self):
        for name, service in self.doc["services"].items():
            self.assertNotIn("ports", service, name)
        server = (ROOT / "docker" / "db-server.sh").read_text()
        self.assertIn("listen_addresses= ", server)
        self.assertIn("--auth-host=reject", server)
        self.assertIn("--auth-local=peer", server)
        subprocess.run(["sh", "-n", str(ROOT / "docker" / "db-server.sh")], check=True)


if __name__ == "__main__":
    unittest.main(verbosity=2)
