"""A Python client of the Exosense map server, written against api/exosense.proto only.

The message classes come from protoc (``protoc --python_out=DIR -I . api/exosense.proto``; Debian:
protobuf-compiler, python3-protobuf); HTTP is python3-requests. Every call sends and receives
protobuf binary and raises ``ServerError`` with the server's Error message on a 4xx/5xx.

    from api import exosense_pb2 as pb
    client = ExosenseClient("http://127.0.0.1:8080", token, pb)
    session = client.create_session("home", device="unit-03")
"""

import time

import requests

PROTOBUF = "application/x-protobuf"


class ServerError(Exception):
    """A 4xx/5xx answer: ``status`` and the server's ``code`` and ``message``."""

    def __init__(self, status, code, message):
        super().__init__(f"HTTP {status} {code}: {message}")
        self.status = status
        self.code = code
        self.message = message


class ExosenseClient:
    def __init__(self, base_url, token, pb, timeout_s=30.0, attempts=4):
        self.base = base_url.rstrip("/")
        self.pb = pb
        self.timeout_s = timeout_s
        self.attempts = attempts
        self.http = requests.Session()
        self.http.headers.update({"Authorization": f"Bearer {token}", "Accept": PROTOBUF})

    def _call(self, method, path, body=None, answer=None, retry=True):
        data = body.SerializeToString() if body is not None else None
        headers = {"Content-Type": PROTOBUF} if data is not None else {}
        delay = 0.2
        for attempt in range(1, self.attempts + 1):
            try:
                response = self.http.request(method, self.base + path, data=data,
                                             headers=headers, timeout=self.timeout_s)
            except requests.ConnectionError:
                if not retry or attempt == self.attempts:
                    raise
                time.sleep(delay)
                delay *= 2
                continue
            if response.status_code >= 500 and retry and attempt < self.attempts:
                time.sleep(delay)
                delay *= 2
                continue
            if response.status_code >= 400:
                error = self.pb.Error()
                try:
                    error.ParseFromString(response.content)
                except Exception:  # Not our Error body (e.g. a proxy's page).
                    error.message = response.text[:200]
                raise ServerError(response.status_code, error.code, error.message)
            if answer is None:
                return response.content
            message = answer()
            message.ParseFromString(response.content)
            return message
        raise AssertionError("unreachable")

    # Maps and versions (clinicians, admins).
    def maps(self):
        return self._call("GET", "/v1/maps", answer=self.pb.MapList)

    def versions(self, map_id):
        return self._call("GET", f"/v1/maps/{map_id}/versions", answer=self.pb.VersionList)

    def rooms(self, map_id, version="latest"):
        return self._call("GET", f"/v1/maps/{map_id}/rooms?version={version}",
                          answer=self.pb.RoomList)

    def trajectory(self, map_id, version="latest"):
        return self._call("GET", f"/v1/maps/{map_id}/versions/{version}/trajectory",
                          answer=self.pb.Trajectory)

    # Sessions (devices).
    def create_session(self, map_name, device=""):
        create = self.pb.SessionCreate(map_name=map_name, device=device)
        # Not idempotent: a retry after a lost answer would open a second session.
        return self._call("POST", "/v1/sessions", create, self.pb.Session, retry=False)

    def session(self, session_id):
        return self._call("GET", f"/v1/sessions/{session_id}", answer=self.pb.Session)

    def put_chunk(self, session_id, chunk_id, chunk):
        return self._call("PUT", f"/v1/sessions/{session_id}/chunks/{chunk_id}", chunk,
                          self.pb.ChunkAck)

    def commit(self, session_id, request=None):
        request = request if request is not None else self.pb.CommitRequest()
        return self._call("POST", f"/v1/sessions/{session_id}/commit", request,
                          self.pb.CommitResult)

    def relocalise(self, map_id, request):
        return self._call("POST", f"/v1/maps/{map_id}/relocalise", request,
                          self.pb.RelocaliseResult)
