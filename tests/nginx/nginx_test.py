"""The map server behind a real nginx with deploy/nginx/exosense.conf (ports and certificate paths
substituted; a self-signed certificate made here): TLS works, limits hold at the proxy, chunked
uploads become Content-Length ones, and slow clients do not tie up the server's workers.

    nginx_test.py EXOSENSE_BINARY SOURCE_DIR
"""

import os
import re
import shutil
import socket
import ssl
import subprocess
import sys
import tempfile
import threading
import time
import unittest

import requests

BINARY, SOURCE = sys.argv[1], sys.argv[2]
NGINX = shutil.which("nginx") or "/usr/sbin/nginx"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port, seconds=10):
    end = time.time() + seconds
    while time.time() < end:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return
        except OSError:
            time.sleep(0.05)
    raise AssertionError(f"nothing listens on {port}")


def run(*args):
    done = subprocess.run([BINARY, *args], capture_output=True, text=True, check=True)
    return done.stdout


@unittest.skipUnless(os.path.exists(NGINX), "nginx is not installed (scripts/setup.sh installs it)")
class BehindNginxTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.mkdtemp(prefix="exo_nginx_")
        os.chmod(cls.dir, 0o755)
        db = os.path.join(cls.dir, "map.db")
        cls.admin = run("token", "create", "--db", db, "--kind", "admin").strip().split("\n")[-1]
        cls.device = run("token", "create", "--db", db, "--kind", "device", "--map",
                         "home").strip().split("\n")[-1]
        cls.server_port = free_port()
        # 2 worker threads: a handful of slow clients would hold all of them without nginx.
        cls.server = subprocess.Popen(
            [BINARY, "serve", "--db", db, "--port", str(cls.server_port), "--threads", "2"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wait_for_port(cls.server_port)

        cert, key = os.path.join(cls.dir, "cert.pem"), os.path.join(cls.dir, "key.pem")
        subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1",
                        "-subj", "/CN=localhost", "-addext", "subjectAltName=DNS:localhost",
                        "-keyout", key, "-out", cert], check=True, capture_output=True)
        cls.cert = cert
        cls.port = free_port()
        with open(os.path.join(SOURCE, "deploy", "nginx", "exosense.conf")) as f:
            site = f.read()
        site = site.replace("listen 443 ssl", f"listen 127.0.0.1:{cls.port} ssl")
        site = site.replace("server 127.0.0.1:8080;", f"server 127.0.0.1:{cls.server_port};")
        site = site.replace("/etc/ssl/exosense/fullchain.pem", cert)
        site = site.replace("/etc/ssl/exosense/privkey.pem", key)
        site = re.sub(r"client_body_timeout\s+\d+s", "client_body_timeout 3s", site)
        assert str(cls.port) in site and cert in site, "the deploy file changed shape"
        d = cls.dir
        conf = os.path.join(d, "nginx.conf")
        user = "user root;\n" if os.geteuid() == 0 else ""
        with open(conf, "w") as f:
            f.write(f"""{user}worker_processes 1;
pid {d}/nginx.pid;
error_log {d}/error.log warn;
events {{ worker_connections 256; }}
http {{
  access_log {d}/access.log;
  client_body_temp_path {d}/body; proxy_temp_path {d}/proxy;
  fastcgi_temp_path {d}/fcgi; uwsgi_temp_path {d}/uwsgi; scgi_temp_path {d}/scgi;
  {site}
}}
""")
        cls.nginx = subprocess.Popen([NGINX, "-p", d, "-c", conf, "-g", "daemon off;"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        wait_for_port(cls.port)
        cls.base = f"https://localhost:{cls.port}"

    @classmethod
    def tearDownClass(cls):
        for process in (cls.nginx, cls.server):
            process.terminate()
            process.wait(timeout=30)
        shutil.rmtree(cls.dir, ignore_errors=True)

    def get(self, path, token=None, extra=None):
        headers = {"Authorization": f"Bearer {token or self.admin}", **(extra or {})}
        return requests.get(self.base + path, headers=headers, verify=self.cert, timeout=10)

    def raw(self, request):
        """Sends raw bytes over TLS and returns the status line nginx answers."""
        context = ssl.create_default_context(cafile=self.cert)
        with socket.create_connection(("127.0.0.1", self.port), timeout=10) as raw:
            with context.wrap_socket(raw, server_hostname="localhost") as tls:
                tls.sendall(request)
                return tls.recv(4096).split(b"\r\n")[0]

    def raw_answer(self, request):
        """Sends raw bytes over TLS and returns all nginx answers until it closes (or 3 s)."""
        context = ssl.create_default_context(cafile=self.cert)
        answer = b""
        with socket.create_connection(("127.0.0.1", self.port), timeout=3) as raw:
            with context.wrap_socket(raw, server_hostname="localhost") as tls:
                tls.sendall(request)
                try:
                    while chunk := tls.recv(4096):
                        answer += chunk
                except (socket.timeout, ssl.SSLError, OSError):
                    pass
        return answer

    def test_a_body_on_a_bodiless_method_is_refused_at_the_proxy(self):
        # The body holds a second request: forwarded on a kept-alive upstream connection, the
        # server would take it for the next one (request smuggling).
        smuggled = (b"GET /v1/maps HTTP/1.1\r\nHost: localhost\r\nAuthorization: Bearer " +
                    self.admin.encode() + b"\r\n\r\n")
        length = b"Content-Length: " + str(len(smuggled)).encode() + b"\r\n"
        for method in (b"GET", b"HEAD", b"OPTIONS"):
            answer = self.raw_answer(method + b" /healthz HTTP/1.1\r\nHost: localhost\r\n" +
                                     length + b"\r\n" + smuggled)
            self.assertTrue(answer.startswith(b"HTTP/1.1 400 "), (method, answer[:200]))
            self.assertEqual(answer.count(b"HTTP/1.1 "), 1, (method, answer[:400]))
            if method != b"HEAD":
                # nginx's own page, not the server's JSON Error: refused in front.
                self.assertIn(b"<title>400 Bad Request</title>", answer, method)
        chunked = self.raw_answer(b"GET /healthz HTTP/1.1\r\nHost: localhost\r\n"
                                  b"Transfer-Encoding: chunked\r\n\r\n" +
                                  hex(len(smuggled))[2:].encode() + b"\r\n" + smuggled +
                                  b"\r\n0\r\n\r\n")
        self.assertTrue(chunked.startswith(b"HTTP/1.1 400 "), chunked[:200])
        self.assertEqual(chunked.count(b"HTTP/1.1 "), 1, chunked[:400])
        # An empty body declared as such is no body; the server is there as before.
        empty = self.raw_answer(b"GET /healthz HTTP/1.1\r\nHost: localhost\r\n"
                                b"Content-Length: 0\r\nConnection: close\r\n\r\n")
        self.assertTrue(empty.startswith(b"HTTP/1.1 200 "), empty[:200])

    def test_tls_reaches_the_server_with_the_token(self):
        health = requests.get(self.base + "/healthz", verify=self.cert, timeout=10)
        self.assertEqual(health.status_code, 200)
        self.assertEqual(health.json()["status"], "ok")
        self.assertEqual(self.get("/v1/maps").status_code, 200)
        self.assertEqual(self.get("/v1/maps", token="exo_" + "y" * 43).status_code, 401)

    def test_limits_hold_at_the_proxy(self):
        # A body declared over client_max_body_size is refused on the headers.
        big = self.raw(b"POST /v1/sessions HTTP/1.1\r\nHost: localhost\r\n"
                       b"Content-Type: application/json\r\nContent-Length: 40000000\r\n\r\n")
        self.assertIn(b" 413 ", big)
        huge_header = self.get("/v1/maps", extra={"X-Big": "z" * 20000})
        self.assertIn(huge_header.status_code, (400, 431, 494))

    def test_chunked_upload_arrives_with_a_length(self):
        def body():
            yield b'{"map_name":'
            yield b'"home","device":"unit-9"}'
        created = requests.post(self.base + "/v1/sessions", data=body(),
                                headers={"Authorization": f"Bearer {self.device}",
                                         "Content-Type": "application/json"},
                                verify=self.cert, timeout=10)
        # Direct, the server refuses chunked bodies (411); nginx buffers them first.
        self.assertEqual(created.status_code, 201, created.text)
        self.assertEqual(created.json()["state"], "open")

    def test_slow_clients_do_not_hold_the_servers_workers(self):
        context = ssl.create_default_context(cafile=self.cert)
        slow = []
        for _ in range(12):  # Six times the server's two workers.
            raw = socket.create_connection(("127.0.0.1", self.port), timeout=10)
            tls = context.wrap_socket(raw, server_hostname="localhost")
            tls.sendall(b"PUT /v1/sessions/1/chunks/c HTTP/1.1\r\nHost: localhost\r\n"
                        b"Content-Type: application/x-protobuf\r\nContent-Length: 100000\r\n"
                        b"Authorization: Bearer " + self.device.encode() + b"\r\n\r\nabc")
            slow.append(tls)
        started = time.time()
        answer = self.get("/v1/maps")
        self.assertEqual(answer.status_code, 200)
        self.assertLess(time.time() - started, 2.0)
        # nginx drops the slow bodies after client_body_timeout (3 s here, 10 s in the file).
        for tls in slow:
            tls.settimeout(10)
            try:
                data = tls.recv(4096)
            except (ssl.SSLError, OSError):
                data = b""
            self.assertTrue(data == b"" or b" 408 " in data, data[:80])
            tls.close()


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
