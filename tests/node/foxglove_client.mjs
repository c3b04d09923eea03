// Foxglove's own client library against a running server: connect with the subprotocol it
// is given (default: the library's own, foxglove.websocket.v1), subscribe to the topics named,
// and print one JSON line when each has its count of messages (or an error line, exit 1).
//   node foxglove_client.mjs ws://127.0.0.1:8765 topic@count [topic@count ...]
// Environment: FOXGLOVE_SUBPROTOCOL (a comma-separated list), FOXGLOVE_ORIGIN (an Origin header).
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, ...wanted] = process.argv.slice(2);
const counts = Object.fromEntries(wanted.map((w) => [w.slice(0, w.lastIndexOf("@")), Number(w.slice(w.lastIndexOf("@") + 1))]));
const topics = Object.keys(counts);
// Exit once stdout has taken the line (a pipe is written asynchronously).
let done = false;
const finish = (result, code) => {
  if (!done) process.stdout.write(JSON.stringify(result) + "\n", () => process.exit(code));
  done = true;
};
const subprotocols = (process.env.FOXGLOVE_SUBPROTOCOL ?? FoxgloveClient.SUPPORTED_SUBPROTOCOL).split(",");
const options = process.env.FOXGLOVE_ORIGIN ? { origin: process.env.FOXGLOVE_ORIGIN } : {};
const wallNs = () => BigInt(Math.round((performance.timeOrigin + performance.now()) * 1e6));

const ws = new WebSocket(url, subprotocols, options);
ws.on("unexpected-response", (_request, response) => {
  let body = "";
  response.on("data", (chunk) => { body += chunk; });
  response.on("end", () => {
    finish({ error: "refused", status: response.statusCode, body }, 1);
  });
});
const client = new FoxgloveClient({ ws });
const decoder = new TextDecoder();
const result = { subprotocol: null, serverInfo: null, channels: {}, messages: {} };
const bySubscription = new Map();

client.on("open", () => { result.subprotocol = ws.protocol; });
client.on("serverInfo", (info) => { result.serverInfo = info; });
client.on("error", (error) => {
  finish({ error: String(error?.message ?? error) }, 1);
});
client.on("advertise", (channels) => {
  for (const channel of channels) {
    result.channels[channel.topic] = channel;
    if (topics.includes(channel.topic) && !result.messages[channel.topic]) {
      result.messages[channel.topic] = [];
      bySubscription.set(client.subscribe(channel.id), channel.topic);
    }
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const topic = bySubscription.get(subscriptionId);
  const messages = result.messages[topic];
  if (messages.length < counts[topic]) {
    // log time and wall clock as decimal strings (ns do not fit a double)
    const message = JSON.parse(decoder.decode(data));
    messages.push({ log_ns: timestamp.toString(), received_ns: wallNs().toString(), message });
  }
  if (topics.every((t) => (result.messages[t]?.length ?? 0) >= counts[t])) {
    finish(result, 0);
  }
});
