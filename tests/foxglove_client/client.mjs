// Foxglove's own WebSocket-protocol client (@foxglove/ws-protocol's FoxgloveClient, over the `ws`
// package) as a probe for tests/integration/test_live_foxglove.py:
//
//   node client.mjs URL TOPIC [COUNT [TIMEOUT_S]]
//
// connects to URL offering only the subprotocol the client library speaks
// (FoxgloveClient.SUPPORTED_SUBPROTOCOL, "foxglove.websocket.v1"), subscribes to TOPIC once it is
// advertised, and prints one JSON line per event on stdout: open (the agreed subprotocol),
// serverInfo, advertise (the channels), message (its log time, the wall time it arrived, the
// decoded JSON payload), error, close. Exits 0 after COUNT messages (COUNT 0: when the server
// closes the connection), 3 on timeout, 4 if the server closed before COUNT messages.
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, topic, countArg = "100", timeoutArg = "60"] = process.argv.slice(2);
const count = Number(countArg);
const out = (obj) => process.stdout.write(JSON.stringify(obj) + "\n");
const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const decoder = new TextDecoder();
let subscription = null;
let received = 0;
const timer = setTimeout(() => {
  out({ event: "timeout", received });
  process.exit(3);
}, Number(timeoutArg) * 1000);

client.on("open", () => out({ event: "open", protocol: ws.protocol }));
client.on("error", (err) => out({ event: "error", error: String(err?.message ?? err) }));
client.on("close", (ev) => {
  out({ event: "close", code: ev?.code ?? null, received });
  clearTimeout(timer);
  process.exit(count === 0 || received >= count ? 0 : 4);
});
client.on("serverInfo", (info) => out({ event: "serverInfo", name: info.name, capabilities: info.capabilities }));
client.on("advertise", (channels) => {
  out({
    event: "advertise",
    channels: channels.map((c) => ({
      id: c.id, topic: c.topic, encoding: c.encoding, schemaName: c.schemaName, schemaEncoding: c.schemaEncoding,
    })),
  });
  const ch = channels.find((c) => c.topic === topic);
  if (ch !== undefined && subscription === null) {
    subscription = client.subscribe(ch.id);
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  if (subscriptionId !== subscription) {
    return;
  }
  received += 1;
  out({
    event: "message",
    wall_s: Date.now() / 1000,
    log_time_ns: timestamp.toString(),
    payload: JSON.parse(decoder.decode(data)),
  });
  if (count > 0 && received >= count) {
    client.close();
  }
});
