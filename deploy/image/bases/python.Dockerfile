# What the Dockerfile needs of python:3.11-slim-bookworm: `python` and `pip` on PATH that install into a
# writable prefix (a venv: Debian's own interpreter refuses pip installs), CA certificates, no compilers.
FROM interject-local/debian:bookworm
RUN apt-get update \
    && apt-get install -y --no-install-recommends python3.11 python3.11-venv ca-certificates netbase tzdata \
    && apt-get clean && rm -rf /var/lib/apt/lists/* \
    && python3.11 -m venv /usr/local/python
ENV PATH=/usr/local/python/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
CMD ["python3"]
