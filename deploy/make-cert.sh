#!/usr/bin/env bash
# A self-signed certificate for the cab's access point: an ECDSA P-256 key and a
# certificate for the names and addresses the cab tablet reaches the service by.
#
#   deploy/make-cert.sh [--out DIR] [--days N] [--name NAME_OR_IP]...
#
#   --out DIR    where craneassist.crt and craneassist.key go (default: /etc/craneassist/tls);
#                the key is written 0600, the certificate 0644
#   --days N     validity (default 825, the longest browsers accept)
#   --name X     a DNS name or an IP address the certificate is for; repeat for each
#                (default: localhost, 127.0.0.1 and ::1)
#
# Then in server.json: "tls": {"certificate": "DIR/craneassist.crt", "private_key":
# "DIR/craneassist.key"}. The tablet's browser will warn about a self-signed certificate
# until it trusts this one: install DIR/craneassist.crt on the tablet as a trusted
# certificate (Android: Settings > Security > Encryption & credentials > Install a
# certificate > CA certificate; iPadOS: open the file, then Settings > General > About >
# Certificate Trust Settings), and compare the SHA-256 fingerprint this script prints with
# the one the tablet shows. A certificate from your own CA or a public one works the same
# way: point server.json at its chain (the server's certificate first) and its key.
set -euo pipefail

out=/etc/craneassist/tls
days=825
names=()
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out=${2:?--out needs a folder}; shift 2 ;;
    --days) days=${2:?--days needs a number}; shift 2 ;;
    --name) names+=("${2:?--name needs a name or an address}"); shift 2 ;;
    -h|--help) sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "make-cert.sh: unknown argument '$1' (try --help)" >&2; exit 2 ;;
  esac
done
case "$days" in ''|*[!0-9]*) echo "make-cert.sh: --days must be a whole number of days" >&2; exit 2 ;; esac
[ ${#names[@]} -gt 0 ] || names=(localhost 127.0.0.1 ::1)
command -v openssl >/dev/null 2>&1 || { echo "make-cert.sh: openssl is missing (deploy/install-deps.sh installs it)" >&2; exit 1; }

san=""
for n in "${names[@]}"; do
  if [[ "$n" =~ ^[0-9.]+$ || "$n" == *:* ]]; then entry="IP:$n"; else entry="DNS:$n"; fi
  san="${san:+$san,}$entry"
done

mkdir -p "$out"
key="$out/craneassist.key"
crt="$out/craneassist.crt"
tmp_key=$(mktemp "$out/.key.XXXXXX")
trap 'rm -f "$tmp_key"' EXIT
(umask 077 && openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$tmp_key" 2>/dev/null)
openssl req -new -x509 -key "$tmp_key" -out "$crt.tmp" -days "$days" -sha256 \
  -subj "/O=craneassist/CN=${names[0]}" \
  -addext "subjectAltName=$san" -addext "keyUsage=critical,digitalSignature" \
  -addext "extendedKeyUsage=serverAuth" -addext "basicConstraints=critical,CA:FALSE" 2>/dev/null
chmod 0600 "$tmp_key"
chmod 0644 "$crt.tmp"
mv "$tmp_key" "$key"
mv "$crt.tmp" "$crt"
trap - EXIT
echo "make-cert.sh: $crt and $key (0600) for $san, valid $days days"
echo "make-cert.sh: $(openssl x509 -in "$crt" -noout -fingerprint -sha256)"
