// A live run's client: the @foxglove/ws-protocol package's FoxgloveClient (npm), over the `ws`
// package's WebSocket, as a third-party viewer would connect. Run by tests/master/test_live.py:
//
//   node live_client.js URL TOPICS SET_AT SET_NAME SET_VALUE
//
// It subscribes to TOPICS (comma-separated), prints every message received as a JSON line
// {"topic", "t" (log time, ns, as text), "data" (base64)}; once a /plant message at or after
// SET_AT ns arrives it sends setParameters([{SET_NAME: SET_VALUE}]) and prints {"sent_after": t};
// it also sends three requests that must be refused (unknown, non-numeric, garbage text) and
// prints the server's status messages and parameter values. It ends when the server closes.
"use strict";
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

const [url, topicList, setAtText, setName, setValueText] = process.argv.slice(2);
const topics = new Set(topicList.split(","));
const setAt = BigInt(setAtText);
// foxglove-sdk servers speak the protocol under the name "foxglove.sdk.v1"; the package names it
// "foxglove.websocket.v1": offer both
const ws = new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const subscriptions = new Map(); // subscription id -> topic
let sent = false;
const out = (obj) => process.stdout.write(JSON.stringify(obj) + "\n");

client.on("open", () => out({ open: true }));
client.on("error", (err) => out({ error: String(err && err.message ? err.message : err) }));
client.on("serverInfo", (info) => out({ serverInfo: info.name, capabilities: info.capabilities }));
client.on("status", (s) => out({ status: s.message, level: s.level }));
client.on("parameterValues", (p) => out({ parameters: p.parameters }));
client.on("advertise", (channels) => {
  for (const ch of channels) {
    if (topics.has(ch.topic)) {
      const id = client.subscribe(ch.id);
      subscriptions.set(id, ch.topic);
      out({ subscribed: ch.topic, encoding: ch.encoding, schemaName: ch.schemaName });
    }
  }
  client.getParameters([], "all");
});
client.on("message", (m) => {
  const topic = subscriptions.get(m.subscriptionId);
  const data = Buffer.from(m.data.buffer, m.data.byteOffset, m.data.byteLength);
  out({ topic, t: m.timestamp.toString(), data: data.toString("base64") });
  if (!sent && topic === "/plant" && m.timestamp >= setAt) {
    sent = true;
    client.setParameters([{ name: setName, value: Number(setValueText) }], "steer");
    out({ sent_after: m.timestamp.toString() });
    client.setParameters([{ name: "controller.no_such_gain", value: 1.0 }], "unknown");
    client.setParameters([{ name: "controller.phi", value: "wide" }], "text");
    ws.send("this is not a message of the protocol {");
  }
});
client.on("close", () => {
  out({ closed: true });
  process.exit(0);
});
