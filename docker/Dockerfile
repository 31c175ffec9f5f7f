# The TIF trust service and its tools. Build from the repository root:
#   docker build -f docker/Dockerfile -t tif .
# The build stage installs the toolchain with the project's own scripts/setup and builds with
# scripts/build, exactly as CI does; the runtime stage carries only runtime libraries and binaries.
FROM debian:bookworm AS build
WORKDIR /src
COPY . .
RUN scripts/setup && scripts/build \
    && mkdir -p /out/bin && cp build/bin/tif-server build/bin/tif-client build/bin/tif-sim \
       build/bin/tif-detect build/bin/tif-health /out/bin/ \
    && cp models/policy_3drones.tifp /out/ && cp -r client/configs /out/configs

FROM debian:bookworm-slim
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgrpc++1.51 libprotobuf32 libabsl20220623 \
       libprometheus-cpp-core1.0 libprometheus-cpp-pull1.0 libprometheus-cpp-push1.0 \
       libevent-2.1-7 libevent-openssl-2.1-7 libevent-pthreads-2.1-7 libssl3 ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /var/lib/tif --create-home tif
COPY --from=build /out/bin/ /usr/local/bin/
COPY --from=build /out/policy_3drones.tifp /usr/share/tif/policy_3drones.tifp
COPY --from=build /out/configs/ /usr/share/tif/configs/
USER tif
VOLUME /var/lib/tif
EXPOSE 50051 8080 9464
# tif-server exits 0 on SIGTERM after draining in-flight calls.
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=3s --start-period=10s --retries=3 \
  CMD ["/usr/local/bin/tif-health", "--address", "127.0.0.1:50051"]
ENTRYPOINT ["/usr/local/bin/tif-server", "--host", "0.0.0.0", "--data_dir", "/var/lib/tif"]
