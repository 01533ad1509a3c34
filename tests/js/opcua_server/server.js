// Test only: an OPC UA server of another implementation than asyncua (node-opcua), serving the
// nodes of a tag map as a DCS would, for the gateway's interoperability test
// (tests/ros/test_gateway_interop.py). Synthetic values, loopback only.
//
//   node server.js SPEC.json
//
// SPEC.json (written by the test from config/dcs_opcua.yaml):
//   {"port": 4841, "namespace_uri": "...", "period_ms": 100, "shed_timeout_ms": 3000,
//    "pki": "<hrsg dcs-pki init DIR>", "work": "<scratch dir>",
//    "nodes": [{"node": "TI-501.PV", "key": "x1_c", "type": "Double", "value": 540.0,
//               "unit": {"code": "CEL", "name": "degC"} | null, "range": [lo, hi] | null,
//               "writable": false, "noise": 0.05}, ...]}
//   "never_remote": true keeps the block LOCAL whatever the gateway writes (a block not
//   configured for remote output).
//   "steps": [{"node": "TIC-501.SP", "value": 537.0, "after_writes": {"node": ..., "count": N}}]
//   sets a node's value once the server has taken N writes of another node (an operator's
//   action at a point of the client's run, whatever the machine's speed); prints
//   {"event": "step", "node": ..., "value": ...}.
//   (noise: amplitude of a uniform jitter added at every tick around "value", in the tag's
//   unit, as a live transmitter's reading moves; 0 or absent: held)
//   A node with "field": true is a field input (a transmitter's PV wired to the DCS's I/O):
//   the server never sets it after its initial value; the field I/O (a client of role "field",
//   tests/ros/_field_io.py) writes it with its own SourceTimestamp, kept as written.
//
// Roles (users.json "role", default "gateway"): "gateway" may write the nodes with
// "writable": true (RemoteOut, Heartbeat, advisory), "field" only the field inputs,
// "read-only" nothing; a writable node another role writes answers BadUserAccessDenied.
//
// Security: only Basic256Sha256 SignAndEncrypt; client certificates trusted from
// PKI/server/trusted/*.der; user name + password checked against PKI/server/users.json
// (PBKDF2-SHA256) with its role. The valve block: LOCAL -> REMOTE at a heartbeat change while
// the permissive is on, back to LOCAL when the heartbeat stops for shed_timeout_ms; FC-601.OUT
// is RemoteOut in REMOTE, the PID output otherwise. Prints one JSON line per event on stdout:
//   {"event": "listening", "url": ...}, {"event": "write", "node": ..., "value": ...} (with
//   "field": true for a field input's write), {"event": "mode", "mode": "REMOTE"}, and at
//   SIGTERM {"event": "summary", "writes": {...}}.
"use strict";
const fs = require("fs");
const path = require("path");
const crypto = require("crypto");
const {
    OPCUAServer, OPCUACertificateManager, SecurityPolicy, MessageSecurityMode, Variant, DataType,
    StatusCodes, makeEUInformation,
} = require("node-opcua");

const spec = JSON.parse(fs.readFileSync(process.argv[2], "utf8"));
const pki = spec.pki;
const users = JSON.parse(fs.readFileSync(path.join(pki, "server", "users.json"), "utf8"));

function say(obj) {
    process.stdout.write(JSON.stringify(obj) + "\n");
}

function roleOf(context) {
    const token = context && context.session && context.session.userIdentityToken;
    const rec = token && token.userName ? users[token.userName] : undefined;
    return rec ? (rec.role || "gateway") : null;
}

function validUser(user, password) {
    const rec = users[user];
    if (!rec || !password) return false;
    const digest = crypto.pbkdf2Sync(password, Buffer.from(rec.salt, "base64"),
        parseInt(rec.rounds, 10), 32, "sha256");
    return crypto.timingSafeEqual(digest, Buffer.from(rec.hash, "base64"));
}

async function main() {
    const root = path.join(spec.work, "pki");
    const certs = new OPCUACertificateManager({ rootFolder: root,
        automaticallyAcceptUnknownCertificate: false });
    await certs.initialize();
    const trusted = path.join(pki, "server", "trusted");
    for (const f of fs.readdirSync(trusted)) {
        if (f.endsWith(".der")) {
            fs.copyFileSync(path.join(trusted, f), path.join(root, "trusted", "certs", f));
        }
    }
    const userCerts = new OPCUACertificateManager({ rootFolder: path.join(spec.work, "userpki"),
        automaticallyAcceptUnknownCertificate: false });
    await userCerts.initialize();
    const server = new OPCUAServer({
        port: spec.port, hostname: "127.0.0.1", resourcePath: "/hrsg/",
        certificateFile: path.join(pki, "server", "cert.der"),
        privateKeyFile: path.join(pki, "server", "key.pem"),
        serverCertificateManager: certs, userCertificateManager: userCerts,
        securityPolicies: [SecurityPolicy.Basic256Sha256],
        securityModes: [MessageSecurityMode.SignAndEncrypt],
        allowAnonymous: false,
        userManager: { isValidUser: validUser },
        serverInfo: { applicationUri: "urn:hrsg-ftc:virtual-dcs:server",
            productUri: "hrsg-ftc-interop-test", applicationName: { text: "node-opcua test DCS" } },
    });
    await server.initialize();
    const space = server.engine.addressSpace;
    const ns = space.registerNamespace(spec.namespace_uri);
    const folder = ns.addFolder(space.rootFolder.objects, { browseName: "HRSG" });
    const store = {};       // node -> value
    const vars = {};        // node -> UAVariable
    const writes = {};
    let heartbeatSeen = null;
    let lastBeatMs = 0;
    let mode = "LOCAL";
    const byKey = {};
    for (const n of spec.nodes) {
        byKey[n.key] = n;
        store[n.node] = n.value;
        const dataType = DataType[n.type];
        const writer = n.writable ? "gateway" : n.field ? "field" : null;
        const access = writer ? "CurrentRead | CurrentWrite" : "CurrentRead";
        const value = {
            get: () => new Variant({ dataType, value: store[n.node] }),
            set: (variant) => {
                store[n.node] = variant.value;
                writes[n.node] = (writes[n.node] || 0) + 1;
                say({ event: "write", node: n.node, value: variant.value });
                return StatusCodes.Good;
            },
        };
        const common = { componentOf: folder, browseName: n.node, nodeId: `s=${n.node}`,
            dataType: n.type, accessLevel: access, userAccessLevel: access,
            minimumSamplingInterval: 0 };
        let v;
        if (n.range) {
            v = ns.addAnalogDataItem({ ...common,
                engineeringUnitsRange: { low: n.range[0], high: n.range[1] },
                engineeringUnits: n.unit ? makeEUInformation(n.unit.code, n.unit.name, n.unit.name)
                    : undefined });
        } else {
            v = ns.addVariable(common);
            if (n.unit) {
                ns.addVariable({ propertyOf: v, browseName: { name: "EngineeringUnits",
                    namespaceIndex: 0 }, dataType: "EUInformation",
                    value: { dataType: DataType.ExtensionObject,
                        value: makeEUInformation(n.unit.code, n.unit.name, n.unit.name) } });
            }
        }
        if (n.writable) {
            v.bindVariable(value, true);
        } else {
            v.setValueFromSource(new Variant({ dataType, value: n.value }), StatusCodes.Good,
                new Date());
        }
        if (writer) {
            v.isUserWritable = (context) => v.isWritable(context) && roleOf(context) === writer;
        }
        if (n.field) {   // a client write keeps its DataValue (SourceTimestamp as written)
            v.on("value_changed", (dv) => {
                store[n.node] = dv.value.value;
                writes[n.node] = (writes[n.node] || 0) + 1;
                say({ event: "write", node: n.node, value: dv.value.value, field: true });
            });
        }
        vars[n.node] = v;
    }
    const node = (key) => byKey[key] && byKey[key].node;
    function tick() {
        const now = Date.now();
        const beat = store[node("heartbeat")];
        const permissive = store[node("permissive")] === true;
        if (beat !== heartbeatSeen) {
            heartbeatSeen = beat;
            lastBeatMs = now;
            if (permissive && mode === "LOCAL" && writes[node("heartbeat")] && !spec.never_remote) {
                mode = "REMOTE";
                say({ event: "mode", mode });
            }
        } else if (mode === "REMOTE" && (now - lastBeatMs > spec.shed_timeout_ms || !permissive)) {
            mode = "LOCAL";
            say({ event: "mode", mode });
        }
        for (const st of spec.steps || []) {
            if (!st.done && (writes[st.after_writes.node] || 0) >= st.after_writes.count) {
                st.done = true;
                byKey[spec.nodes.find((n) => n.node === st.node).key].value = st.value;
                store[st.node] = st.value;
                say({ event: "step", node: st.node, value: st.value });
            }
        }
        store[node("mode")] = mode;
        store[node("u_cmd_kg_s")] = mode === "REMOTE" ? store[node("remote_out")]
            : store[node("pid_output")];
        const stamp = new Date();
        for (const n of spec.nodes) {
            if (n.noise) {
                store[n.node] = n.value + n.noise * (2 * Math.random() - 1);
            }
            if (!n.writable && !n.field) {
                vars[n.node].setValueFromSource(
                    new Variant({ dataType: DataType[n.type], value: store[n.node] }),
                    StatusCodes.Good, stamp);
            }
        }
    }
    await server.start();
    const timer = setInterval(tick, spec.period_ms);
    say({ event: "listening", url: server.getEndpointUrl() });
    const stop = async () => {
        clearInterval(timer);
        say({ event: "summary", writes, mode });
        await server.shutdown(0);
        process.exit(0);
    };
    process.on("SIGTERM", stop);
    process.on("SIGINT", stop);
}

main().catch((err) => {
    process.stderr.write(`node-opcua test server: ${err && err.stack ? err.stack : err}\n`);
    process.exit(1);
});
