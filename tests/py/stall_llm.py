"""An OpenAI-compatible endpoint that answers nothing for a long time: every request waits
STALL_S seconds, then gets a 503. The live tests point the planner at it to show that a slow
LLM holds up no other agent.

    python3 stall_llm.py PORT STALL_S
"""

import http.server
import socketserver
import sys
import time


class Stall(http.server.BaseHTTPRequestHandler):
    def do_POST(self):
        length = int(self.headers.get("Content-Length", 0))
        self.rfile.read(length)
        time.sleep(float(sys.argv[2]))
        self.send_response(503)
        self.end_headers()

    def log_message(self, *args):
        pass


class Server(socketserver.ThreadingMixIn, http.server.HTTPServer):
    daemon_threads = True


if __name__ == "__main__":
    Server(("127.0.0.1", int(sys.argv[1])), Stall).serve_forever()
