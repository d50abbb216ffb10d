"""The server driven by a client nobody on the C++ side wrote: Python, with classes protoc
generates from api/exosense.proto and python3-requests.

Flow: `exosense map` stores 7-Scenes RedKitchen; `exosense token create` makes a device and a
clinician token; `exosense serve` serves it. The device uploads a session (real JPEG frames) in
chunks, resends one, commits; relocalises frame 950; the clinician reads versions, rooms and the
trajectory; refusals are checked.

    client_flow_test.py EXOSENSE_BINARY SOURCE_DIR DATA_DIR
"""

import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import unittest

BINARY, SOURCE, DATA = sys.argv[1], sys.argv[2], sys.argv[3]
KITCHEN = os.path.join(DATA, "7scenes-redkitchen")
sys.path.insert(0, os.path.join(SOURCE, "clients", "python"))
from exosense_client import ExosenseClient, ServerError  # noqa: E402


def run(*args):
    done = subprocess.run([BINARY, *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise AssertionError(f"exosense {' '.join(args)}: {done.returncode}\n{done.stderr}")
    return done.stdout


def read(path):
    with open(path, "rb") as f:
        return f.read()


class ClientFlowTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.mkdtemp(prefix="exo_python_client_")
        subprocess.run(["protoc", f"--python_out={cls.dir}", "-I", SOURCE,
                        os.path.join(SOURCE, "api", "exosense.proto")], check=True)
        sys.path.insert(0, cls.dir)
        from api import exosense_pb2  # noqa: E402
        cls.pb = exosense_pb2
        cls.db = os.path.join(cls.dir, "server.db")
        run("map", "--dataset", KITCHEN, "--db", cls.db, "--map", "kitchen", "--poses",
            "groundtruth", "--depth-factor", "1000", "--quiet")
        token = lambda *flags: run("token", "create", "--db", cls.db, *flags).strip().split("\n")[-1]
        cls.device = token("--kind", "device", "--map", "kitchen")
        cls.clinician = token("--kind", "clinician", "--map", "kitchen")
        port_file = os.path.join(cls.dir, "port")
        cls.server = subprocess.Popen([BINARY, "serve", "--db", cls.db, "--port", "0",
                                       "--port-file", port_file],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(200):
            if os.path.exists(port_file):
                break
            time.sleep(0.05)
        with open(port_file) as f:
            cls.base = f"http://127.0.0.1:{int(f.read())}"

    @classmethod
    def tearDownClass(cls):
        cls.server.terminate()
        cls.server.wait(timeout=30)
        shutil.rmtree(cls.dir, ignore_errors=True)

    def intrinsics(self):
        return self.pb.CameraIntrinsics(model="pinhole-radtan", width=640, height=480,
                                        fx=585, fy=585, cx=320, cy=240)

    def test_device_uploads_relocalises_and_clinician_reads(self):
        pb = self.pb
        device = ExosenseClient(self.base, self.device, pb)
        clinician = ExosenseClient(self.base, self.clinician, pb)
        kitchen = [m for m in clinician.maps().maps if m.name == "kitchen"][0]

        session = device.create_session("kitchen", device="python-unit")
        self.assertEqual(session.state, "open")
        for first in (0, 3):
            chunk = pb.SessionChunk()
            for seq in range(first, first + 3):
                kf = chunk.keyframes.add(seq=seq, timestamp_s=seq * 0.1, depth_scale_m=0.001)
                kf.T_world_body.CopyFrom(pb.Pose(tx=0.1 * seq, qw=1.0))
                kf.intrinsics.CopyFrom(self.intrinsics())
                kf.color.CopyFrom(pb.EncodedImage(
                    codec="jpeg", width=640, height=480,
                    data=read(os.path.join(KITCHEN, f"rgb/frame-{seq * 10:06d}.color.jpg"))))
            ack = device.put_chunk(session.id, f"kf-{first}", chunk)
            self.assertEqual(ack.keyframe_count, first + 3)
            # Resending a chunk (a retry) is a no-op.
            self.assertEqual(device.put_chunk(session.id, f"kf-{first}", chunk).keyframe_count,
                             first + 3)
        self.assertEqual(list(device.session(session.id).chunk_ids), ["kf-0", "kf-3"])
        result = device.commit(session.id)
        self.assertGreater(result.version_id, kitchen.latest_version_id)

        # "Where am I?" for frame 950 against the mapped version (the upload added no features).
        query = pb.RelocaliseRequest(
            version_id=kitchen.latest_version_id, depth_scale_m=0.001,
            color=read(os.path.join(KITCHEN, "rgb/frame-000950.color.jpg")),
            depth=read(os.path.join(KITCHEN, "depth/frame-000950.depth.png")))
        query.intrinsics.CopyFrom(self.intrinsics())
        fix = device.relocalise(kitchen.id, query)
        self.assertTrue(fix.localised, fix.reason)
        truth = None
        with open(os.path.join(KITCHEN, "groundtruth.txt")) as f:
            for line in f:
                fields = line.split()
                if fields and not line.startswith("#") and abs(float(fields[0]) - 950 / 30) < 1e-4:
                    truth = [float(v) for v in fields[1:4]]
        p = fix.T_world_body
        # The relocaliser's 7-Scenes figure: 45 of 45 frames within 5 cm (BENCHMARKS.md).
        self.assertLess(math.dist([p.tx, p.ty, p.tz], truth), 0.05)

        # The clinician sees the new version on top of the old one, and its trajectory. Not yet
        # merged, it is pending: the home's map served is still the mapped version.
        versions = clinician.versions(kitchen.id).versions
        self.assertEqual(versions[-1].id, result.version_id)
        self.assertEqual(list(versions[-1].parent_ids), [kitchen.latest_version_id])
        trajectory = clinician.trajectory(kitchen.id, result.version_id)
        self.assertEqual(len(trajectory.sessions), 2)
        self.assertEqual(len(trajectory.sessions[1].poses), 6)
        self.assertEqual(len(clinician.trajectory(kitchen.id).sessions), 1)
        self.assertEqual(clinician.rooms(kitchen.id).version_id, kitchen.latest_version_id)
        self.assertEqual(clinician.rooms(kitchen.id, result.version_id).version_id,
                         result.version_id)

    def test_refusals(self):
        pb = self.pb
        clinician = ExosenseClient(self.base, self.clinician, pb)
        with self.assertRaises(ServerError) as refused:
            clinician.create_session("kitchen")
        self.assertEqual(refused.exception.status, 403)
        device = ExosenseClient(self.base, self.device, pb)
        with self.assertRaises(ServerError) as other:
            device.create_session("someone-elses-home")
        self.assertEqual(other.exception.status, 403)
        nobody = ExosenseClient(self.base, "exo_" + "x" * 43, pb)
        with self.assertRaises(ServerError) as unknown:
            nobody.maps()
        self.assertEqual(unknown.exception.status, 401)
        bad = pb.RelocaliseRequest(color=b"not an image", depth_scale_m=0.001)
        bad.intrinsics.CopyFrom(self.intrinsics())
        with self.assertRaises(ServerError) as image:
            device.relocalise(1, bad)
        self.assertEqual(image.exception.status, 400)
        self.assertIn("not a PNG or JPEG", image.exception.message)


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
