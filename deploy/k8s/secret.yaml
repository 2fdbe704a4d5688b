# The shared actor token (SOAP_TOKEN). Replace the value before applying:
#   kubectl create secret generic soaprl-token --from-literal=token="$(openssl rand -hex 16)" \
#     --dry-run=client -o yaml | kubectl apply -f -
apiVersion: v1
kind: Secret
metadata:
  name: soaprl-token
  labels: {app.kubernetes.io/name: soaprl}
type: Opaque
stringData:
  token: soaprl-change-me
