# What the Dockerfile needs of node:20.19-bookworm-slim: node and npm on PATH (the npm registry's
# node-linux-<arch> binary and npm package, unpacked by build_bases.sh into this context).
FROM interject-local/debian:bookworm
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates \
    && apt-get clean && rm -rf /var/lib/apt/lists/*
COPY node/bin/node /usr/local/bin/node
COPY npm/ /usr/local/lib/node_modules/npm/
RUN ln -s ../lib/node_modules/npm/bin/npm-cli.js /usr/local/bin/npm \
    && ln -s ../lib/node_modules/npm/bin/npx-cli.js /usr/local/bin/npx \
    && node --version && npm --version
CMD ["node"]
